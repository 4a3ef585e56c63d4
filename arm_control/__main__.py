"""`python -m arm_control`: the arm-control command line."""

import signal
import sys

# The guard matters: a spawned worker (experiments.solves) imports this module again, as
# __mp_main__, and must not run the command line a second time.
if __name__ == "__main__":
    # Handled before anything else is imported: a signal while the command line's modules
    # load ends the process with one line, never a traceback (cli.main takes over from here).
    from arm_control import interrupts

    for _sig in interrupts.SIGNALS:
        if signal.getsignal(_sig) in (signal.default_int_handler, signal.SIG_DFL):
            signal.signal(_sig, interrupts.quit_at_start("arm-control"))
    from arm_control.cli.main import main

    sys.exit(main())
