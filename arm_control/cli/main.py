"""The `arm-control` command line: one subcommand per module, errors as one line."""

from __future__ import annotations

import argparse
import importlib
import sys

from arm_control.errors import ArmControlError

# Each module has configure(parser) and main(args) -> exit code.
COMMANDS = {
    "simulate": ("arm_control.cli.simulate", "run one closed-loop simulation"),
    "identify": (
        "arm_control.identification.fit",
        "identify f_hat, g_hat and phi_hat by differential evolution",
    ),
    "sweep": (
        "arm_control.experiments.sweep",
        "run every controller on N randomised arms, batched",
    ),
    "compare": (
        "arm_control.experiments.compare",
        "the controller ladder on every scenario, and the ablation",
    ),
    "demo": (
        "arm_control.cli.demo",
        "the paper's comparison on the default arm, into runs/latest/",
    ),
    "bench": ("arm_control.bench", "measure the speed of every part, in one run"),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only `command`'s module is imported, so start-up stays fast."""
    parser = argparse.ArgumentParser(prog="arm-control", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if name == command:
            importlib.import_module(module).configure(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(command).parse_args(argv)
    try:
        return int(importlib.import_module(args._module).main(args))
    except ArmControlError as exc:
        print(f"arm-control {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"arm-control {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
