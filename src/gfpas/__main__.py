import signal
import sys

from gfpas.app import main
from gfpas.termination import Terminated

_MULTIRUN_FLAGS = ("-m", "--multirun")


def _multirun_flag_last(argv: list[str]) -> list[str]:
    """Hydra's argparse takes overrides only before its flags; users write `-m` anywhere
    (`python -m gfpas task=X -m a=1,2`), so move the flag to the end."""
    flags = [a for a in argv if a in _MULTIRUN_FLAGS]
    return [a for a in argv if a not in _MULTIRUN_FLAGS] + flags[:1]


if __name__ == "__main__":
    sys.argv[1:] = _multirun_flag_last(sys.argv[1:])
    try:
        main()
    except Terminated as stop:
        # The run is marked KILLED by now; exit as a process ended by SIGTERM reports it.
        print(f"gfpas: stopped: {stop}", file=sys.stderr)
        sys.exit(128 + signal.SIGTERM)
