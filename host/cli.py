"""The ``lanner`` command line."""

import argparse
import sys
from importlib.metadata import version


def _demo(args):
    from .demo import DemoError, run_demo

    try:
        summary = run_demo(args.out)
    except DemoError as error:
        print(f"lanner demo: error: {error}", file=sys.stderr)
        return 1
    return 0 if summary["agree"] else 2


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="lanner",
        description="Visual sense-and-avoid front end: gateware proven against a golden model.")
    parser.add_argument("--version", action="version", version=f"lanner {version('lanner')}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = commands.add_parser(
        "demo", help="run the bundled real frame through golden and simulated gateware")
    demo.add_argument("--out", default="lanner-out/demo",
                      help="output folder (default: %(default)s)")
    demo.set_defaults(handler=_demo)
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except KeyboardInterrupt:
        print("lanner: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
