import signal
import sys

try:
    from lmcore.cli import main
except KeyboardInterrupt:  # Ctrl-C while the command line's modules are imported
    print("lmcore: interrupted", file=sys.stderr)
    sys.exit(130)

status = main()
# The run has ended: a Ctrl-C now would only break the interpreter's shutdown (atexit
# handlers, numba's threads) with "Exception ignored ... Traceback" after the run's output.
signal.signal(signal.SIGINT, signal.SIG_IGN)
sys.exit(status)
