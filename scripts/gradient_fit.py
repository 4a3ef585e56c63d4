"""The network of eq. (9) fitted by gradient (Adam) instead of DE, at several widths.

`arm-control identify` searches the hidden layer by DE and solves the heads by least
squares (the paper's method). On the seven-link arm that leaves f_hat 42 to 93 % off
(docs/n-hinge.md): this script measures what a wider network fitted by Adam
(`fit.adam_fit`, every weight by gradient, full batch, a cosine-decayed rate) makes of the
same excitation, joint by joint, so that the gap can be put on the search, on the width or
on the data. Everything is seeded: the same arguments give the same figures.

    .venv/bin/python scripts/gradient_fit.py --scenario scripts/scenarios/seven_link.toml
        --rollouts 2000 --hidden 16,64 --steps 3000 [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from arm_control import files
from arm_control.errors import ArmControlError
from arm_control.identification import excitation, fit
from arm_control.identification.network import Architecture
from arm_control.scenario import spec

#: The per-joint figures reported, as `fit.evaluate_per_joint` names them.
FIGURES = ("nmse_heldout", "f_rel_rmse", "f_rmse_over_acc_std", "g_rel_rmse",
           "coupling_rel_rmse")  # fmt: skip


def measure(
    scenario_path: str | None, rollouts: int, widths: list[int], steps: int, lr: float, seed: int
) -> dict[str, Any]:
    """The excitation `identify --rollouts R --seed S` collects, then one Adam fit per
    width: its training J, seconds and held-out figures per joint."""
    sc = spec.load(scenario_path)
    opts = fit.IdentifyOptions(
        seed=seed, excitation=excitation.ExcitationOptions(rollouts=rollouts, stride=10)
    )
    data = excitation.collect(sc, opts.excitation_options())
    fits = []
    for hidden in widths:
        start = time.perf_counter()
        arch = Architecture(hidden, opts.g_min, data.n_joints)
        network, J = fit.adam_fit(data, arch, seed, steps=steps, lr=lr)
        per = fit.evaluate_per_joint(network, data)
        fits.append({
            "hidden": hidden, "parameters": network.arch.size, "steps": steps, "lr": lr,
            "J_train": J, "wall_s": time.perf_counter() - start,
            **{k: per[k] for k in FIGURES},
        })  # fmt: skip
    return {
        "scenario": scenario_path,
        "joints": list(data.joint_names),
        "rollouts": rollouts,
        "seed": seed,
        "samples": {"train": len(data.train), "heldout": len(data.heldout)},
        "fits": fits,
    }


def _ints(text: str) -> list[int]:
    try:
        out = [int(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected widths like 16,64, got {text!r}") from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"widths must be >= 1, got {text!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=None, help="scenario TOML (default: the paper's arm)")
    p.add_argument("--rollouts", type=int, default=2000, help="excitation rollouts")
    p.add_argument("--hidden", type=_ints, default=[16, 64], help="widths, e.g. 16,64")
    p.add_argument("--steps", type=int, default=3000, help="Adam steps per fit")
    p.add_argument("--lr", type=float, default=1e-2, help="Adam's initial learning rate")
    p.add_argument("--seed", type=int, default=0, help="the excitation's and the fits' seed")
    p.add_argument("--json", default=None, help="write the figures to this file")
    args = p.parse_args(argv)
    for name in ("rollouts", "steps"):
        if getattr(args, name) < 2:
            p.error(f"--{name} must be >= 2")
    if not args.lr > 0:
        p.error("--lr must be > 0")
    if args.json and not Path(args.json).resolve().parent.is_dir():
        p.error(f"--json {args.json}: its folder does not exist")
    try:
        out = measure(args.scenario, args.rollouts, args.hidden, args.steps, args.lr, args.seed)
    except ArmControlError as exc:
        print(f"gradient_fit: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gradient_fit: interrupted; nothing was written", file=sys.stderr)
        return 130
    names = out["joints"]
    train = out["samples"]["train"]
    print(f"{train} training samples over {len(names)} joints ({', '.join(names)})")
    for f in out["fits"]:
        print(f"H {f['hidden']} ({f['parameters']} weights), {f['steps']} steps: "
              f"J {f['J_train']:.3e}, {f['wall_s']:.0f} s")  # fmt: skip
        for k in FIGURES:
            print(f"  {k}: " + " ".join(f"{x:.3f}" for x in f[k]))
    if args.json:
        try:
            files.write_text(args.json, json.dumps(out, indent=2) + "\n")
        except ArmControlError as exc:
            print(f"gradient_fit: error: --json: {exc} (the figures are above)", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    code = main()
    if code == 130:
        # After Ctrl-C, skip the interpreter's teardown of torch (seconds): out within 2 s.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
