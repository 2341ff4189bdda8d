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


def _resources(args):
    import json
    import tempfile

    from ..bitstream.synth import kernel_table, synthesize

    with tempfile.TemporaryDirectory() as work:
        for label, (make, name) in kernel_table(args.max_width, args.max_roi).items():
            try:
                figures = synthesize(make(), name, work)
            except RuntimeError as error:
                print(f"lanner resources: error: {error}", file=sys.stderr)
                return 1
            print(json.dumps({"kernel": label, **figures}), flush=True)
    return 0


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
    resources = commands.add_parser(
        "resources", help="synthesise each kernel alone for the ECP5 and print its cells (JSON lines)")
    resources.add_argument("--max-width", type=int, default=2304, help="frame width (default: %(default)s)")
    resources.add_argument("--max-roi", type=int, default=128, help="ROI side (default: %(default)s)")
    resources.set_defaults(handler=_resources)
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except KeyboardInterrupt:
        print("lanner: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
