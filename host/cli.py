"""The ``lanner`` command line."""

import argparse
import math
import os
import sys
from pathlib import Path
from importlib.metadata import version


def _number(convert, accept, what):
    """An argparse type: the text converted, when ``accept`` takes it; else ``what`` it must be."""
    def parse(text):
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not accept(value):
            raise argparse.ArgumentTypeError(f"must be {what}, not {text!r}")
        return value
    return parse


def _between(bounds, unit):
    low, high = bounds
    return _number(float, lambda value: low <= value <= high,
                   f"between {low:.15g} and {high:.15g} {unit}")


def _mp4(text):
    if not text.lower().endswith(".mp4") or text.lower() == ".mp4":
        raise argparse.ArgumentTypeError(f"must be a file name ending in .mp4, not {text!r}")
    return Path(text)


_positive_int = _number(int, lambda value: value >= 1, "a positive integer")
_non_negative_int = _number(int, lambda value: value >= 0, "a non-negative integer")
_positive_float = _number(float, lambda value: 0 < value < float("inf"), "a positive number")


def _demo(args):
    from .demo import DemoError, run_demo

    try:
        summary = run_demo(args.out)
    except DemoError as error:
        print(f"lanner demo: error: {error}", file=sys.stderr)
        return 1
    return 0 if summary["agree"] else 2


def _run(args):
    from .run import run

    return run(args.input, args.out, backend=args.backend, board=args.board,
               config_file=args.config, settings=args.set or (), hfov=args.hfov, fps=args.fps,
               kind=args.filter, video=args.video, pixels=args.pixels, downscale=args.downscale,
               stall_s=args.stall_timeout)


def _scene(args):
    from .scene import Camera, write_scene

    try:
        camera = Camera(args.width, args.height, args.hfov, args.mount)
        out = write_scene(args.out, args.encounter, camera, args.frames, args.fps, args.clouds,
                          args.seed, start=args.start, target_sky=args.target_sky,
                          quality=args.quality)
    except ValueError as error:
        print(f"lanner scene: error: {error}", file=sys.stderr)
        return 2
    print(f"lanner scene: {args.frames} frames in {out / 'frames'}, truth in {out / 'truth.jsonl'}",
          file=sys.stderr)
    return 0


def _eval(args):
    from .datasets import DatasetError
    from .config import board_build
    from .engine import Engine, EngineError
    from .evalrun import plan, run

    if args.real and not ((args.real / "halmstad" / "dev" / "clips").is_dir()
                          or (args.real / "aot").is_dir()):
        print(f"lanner eval: error: {args.real}: holds neither halmstad/dev/clips/ nor aot/",
              file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)        # before minutes of work, not after
    real = args.real or (None if args.halmstad or args.aot else _shared_data())
    try:
        work = plan(args.suite, args.seed, real, args.halmstad, args.aot, args.downscale,
                    render=not args.no_render, build=board_build(args.board), board=args.board)
    except DatasetError as error:
        print(f"lanner eval: error: {error}", file=sys.stderr)
        return 2
    if not work.units:
        print("lanner eval: error: nothing to evaluate: --no-render and no real data",
              file=sys.stderr)
        return 2
    in_memory = [url for url in (args.halmstad, args.aot) if url and url.startswith("memory://")]
    if in_memory and (args.workers != 0 or args.cluster):
        print(f"lanner eval: error: {in_memory[0]}: memory:// data is held by this process "
              f"alone; run it with --workers 0", file=sys.stderr)
        return 2
    workers = args.workers if args.workers is not None else min(os.cpu_count() or 2,
                                                                 len(work.units))
    try:
        engine = Engine(workers, args.cluster)
    except EngineError as error:
        print(f"lanner eval: error: {error}", file=sys.stderr)
        return 2
    with engine:
        report = run(engine, work, args.out, args.resume, _units_progress)
    if sys.stderr.isatty():
        print(file=sys.stderr)      # past the progress bar
    failed = report["failed_units"]
    for name, reason in failed.items():
        print(f"lanner eval: {name}: {reason}", file=sys.stderr)
    print(f"lanner eval: {args.board + ': ' if args.board else ''}{_eval_summary(report)}; "
          + (f"{len(failed)} of {len(work.units)} units failed; " if failed else "")
          + f"report in {args.out / 'report.json'}", file=sys.stderr)
    return 1 if failed else 0


def _eval_summary(report):
    """The report's headline figures in one line."""
    def figure(value, form):
        return "-" if value is None else format(value, form)

    parts = []
    if "rendered" in report:
        overall, camera = report["rendered"]["overall"], report["rendered"]["camera"]
        parts.append(f"rendered {overall['frames']} frames ({camera['width']}x{camera['height']}), "
                     f"detection rate "
                     f"{figure(overall['detection_rate'], '.2f')}, false alarms per frame "
                     f"{figure(overall['false_alarms_per_frame'], '.2f')}")
    for name, field in report["field"].items():
        if name != "rule" and field["edr"] is not None:
            parts.append(f"{name} EDR {field['edr']:.2f} at "
                         f"{figure(field['false_alarms_per_hour'], '.1f')} false alarms per hour")
    # The real data's figures: a run without renders has them alone.
    for name in ("halmstad_dev", "halmstad", "aot"):
        if name in report:
            overall = report[name]["overall"]
            parts.append(f"{name} {overall['labelled_frames']} labelled frames, detection rate "
                         f"{figure(overall['detection_rate'], '.3f')}, false alarms per frame "
                         f"{figure(overall['false_alarms_per_frame'], '.4f')}")
    if "aot_false_alarms" in report:
        parts.append(f"AOT stills false alarms per frame "
                     f"{figure(report['aot_false_alarms']['false_alarms_per_frame'], '.2f')}")
    if "targets" in report:
        goals = report["targets"].values()
        measured = [goal for goal in goals if goal["measured"]]
        parts.append(f"goals met {sum(bool(goal['met']) for goal in measured)} of "
                     f"{len(measured)} measured"
                     + (f" ({len(goals) - len(measured)} not measured)"
                        if len(measured) < len(goals) else ""))
    return "; ".join(parts) or "no unit finished"


def _units_progress(done, total, width=30):
    """A progress bar of the evaluation's units, on a terminal."""
    if sys.stderr.isatty():
        filled = width * done // max(total, 1)
        print(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} units", end="",
              file=sys.stderr, flush=True)


def _config(args):
    import json

    from .config import board_build, describe
    print(json.dumps(describe(args.board, board_build(args.board)), indent=2))
    return 0


def _bench(args):
    import json

    from ..sim.fast import ModelError
    from ..sim.runner import SimulationFailed
    from .bench import run_bench
    from .engine import EngineError

    try:
        figures = run_bench(minimum_s=args.seconds)
    except (ModelError, SimulationFailed, EngineError) as error:
        print(f"lanner bench: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(figures, allow_nan=False))
    else:
        for key, value in figures.items():
            if isinstance(value, float):
                print(f"{key:>24}: {value:.3f}")
    return 0


def _shared_data():
    """The project's shared real data, when this is a checkout beside it."""
    candidate = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
    return candidate if candidate.is_dir() else None


def _resources(args):
    import json
    import tempfile

    from ..bitstream.synth import blocks, kernel_table, synthesize

    with tempfile.TemporaryDirectory() as work:
        try:
            if args.board:
                from ..bitstream.boards import target
                from ..rtl.top import Top
                build = target(args.board).build
                for block, figures in blocks(Top(build), "top", work).items():
                    print(json.dumps({"board": args.board, "block": block, **figures}), flush=True)
                return 0
            for label, (make, name) in kernel_table(args.max_width, args.max_roi).items():
                print(json.dumps({"kernel": label, **synthesize(make(), name, work)}), flush=True)
        except (RuntimeError, ValueError) as error:
            print(f"lanner resources: error: {error}", file=sys.stderr)
            return 1
    return 0


def _build(args):
    from ..bitstream.build import BuildError, build

    out = args.out or Path("lanner-out") / "build" / args.board
    print(f"building {args.board} into {out} (Yosys, nextpnr-ecp5, ecppack; a few minutes)",
          flush=True)
    try:
        report = build(args.board, out, seed=args.seed)
    except BuildError as error:
        print(f"lanner build: error: {error}", file=sys.stderr)
        return 2
    clocks = ", ".join(f"{name} {report['fmax_mhz'][name]:.1f}/{report['target_mhz'][name]:.1f} MHz"
                       for name in report["fmax_mhz"])
    print(f"{report['board']} ({report['device']}): {report['lut4']} LUT4, {report['ff']} FF, "
          f"{report['ebr']} EBR, {report['mult18']} MULT18; Fmax/target {clocks}")
    print(f"bitstream {report['bitstream']}, report {Path(out) / 'report.json'}, "
          f"{report['seconds']:.0f} s")
    failures = [f"{name} misses {report['target_mhz'][name]} MHz by {-slack} MHz"
                for name, slack in report["slack_mhz"].items() if slack < 0]
    over = [f"{key} over budget by {-margin}"
            for key, margin in report.get("margin", {}).items() if margin < 0]
    if over and args.no_budget:
        print(f"not within the data-sheet budget ({'; '.join(over)}), as --no-budget allows")
    else:
        failures += over
    if failures:
        print(f"lanner build: {args.board} fails: {'; '.join(failures)}", file=sys.stderr)
        return 1
    if report.get("budget_met"):
        print("within budget, margins: "
              + ", ".join(f"{key} {margin}" for key, margin in report["margin"].items()))
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error in one line (``lanner run --help`` shows the usage)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser():
    from ..bitstream.boards import TARGETS
    from ..golden.build import DEFAULT_BUILD
    from .config import fields_help
    from .estimate import FIELD_OF_VIEW, FRAME_RATE
    from .scene import CLOUDS, ENCOUNTERS, TARGET_SKIES

    field_of_view, frame_rate = _between(FIELD_OF_VIEW, "degrees"), _between(FRAME_RATE, "frames/s")
    parser = _Parser(
        prog="lanner",
        description="Visual sense-and-avoid front end: gateware proven against a golden model.")
    parser.add_argument("--version", action="version", version=f"lanner {version('lanner')}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = commands.add_parser(
        "demo", help="run the bundled real frame through golden and simulated gateware")
    demo.add_argument("--out", default="lanner-out/demo",
                      help="output folder (default: %(default)s)")
    demo.set_defaults(handler=_demo)
    run = commands.add_parser(
        "run", help="detect and track in a video, an image, a folder of frames, a camera or a "
                    "stream",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="configuration fields (--set NAME=VALUE, --config FILE.json), with the defaults "
               "of the default build\n(a board's: lanner config --board NAME; Kalman noise in "
               "raw fixed point):\n" + fields_help(DEFAULT_BUILD))
    run.add_argument("input", help="video file, image, folder of frames (sorted by name), scene "
                                   "folder, camera (/dev/videoN or its index N) or stream URL "
                                   "(rtsp://, http://, ...)")
    run.add_argument("--backend", choices=["golden", "sim", "usb"], default="golden",
                     help="where the pipeline runs (default: %(default)s)")
    run.add_argument("--board", choices=sorted(TARGETS),
                     help="run this board's build (sizes and default configuration) in the golden "
                          "model or the simulated gateware; with usb, the device must be this "
                          "board's (default: the default build, 2304x2304, window 15, ROI 128; "
                          "usb: the device's own)")
    run.add_argument("--config", type=Path, metavar="FILE.json",
                     help="configuration fields replacing the build's defaults (a JSON object, or "
                          "what lanner config prints)")
    run.add_argument("--set", action="append", metavar="NAME=VALUE",
                     help="one configuration field (repeatable; wins over --config), e.g. "
                          "--set k_g=11 --set c_g=14")
    run.add_argument("--out", type=Path, default=Path("results.jsonl"),
                     help="results, one JSON object per frame, or - for standard output; "
                          "written to OUT.partial and moved over OUT when the run ends "
                          "(default: %(default)s)")
    run.add_argument("--hfov", type=field_of_view,
                     help="horizontal field of view, degrees (adds bearing, range and collision "
                          "risk; a scene folder brings its own)")
    run.add_argument("--fps", type=frame_rate,
                     help="frame rate of a frame folder or an image (a video or a stream brings "
                          "its own; a scene folder's is replaced)")
    run.add_argument("--filter", choices=["ukf", "ekf"], default="ukf",
                     help="relative-state estimator for range and risk (default: %(default)s)")
    run.add_argument("--video", type=_mp4,
                     help="also write an annotated MP4 video (ROI, blob, detection, status)")
    run.add_argument("--pixels", choices=["bgr", "gray"], default="bgr",
                     help="pixels sent: bgr (the device converts them to gray) or gray "
                          "(converted here exactly as the device would: the same results from a "
                          "third of the bytes, and the sim backend three times faster); "
                          "default: %(default)s")
    run.add_argument("--downscale", type=_positive_int, default=1, metavar="N",
                     help="shrink each frame N times in width and height (OpenCV's area average) "
                          "before it is sent, for frames larger than the device's build, e.g. "
                          "2448x2048 with N=2; positions, sizes and the video are then those of "
                          "the shrunk frame (default: %(default)s)")
    run.add_argument("--stall-timeout", type=_positive_float, default=5.0, metavar="SECONDS",
                     help="a camera or stream that delivers no frame for this long has stalled "
                          "and ends the run (default: %(default)s)")
    run.set_defaults(handler=_run)
    scene = commands.add_parser("scene", help="render an encounter with ground truth")
    scene.add_argument("--encounter", choices=sorted(ENCOUNTERS), default="head-on",
                       help="geometry of own aircraft and intruder (default: %(default)s)")
    scene.add_argument("--clouds", choices=CLOUDS, default="clear",
                       help="cloud contrast (default: %(default)s)")
    scene.add_argument("--target-sky", choices=TARGET_SKIES, default="any",
                       help="behind the intruder: clouds where they fall, clear sky (cloud edges "
                            "elsewhere) or a cloud (default: %(default)s)")
    scene.add_argument("--quality", type=_number(int, lambda value: 1 <= value <= 100,
                                                 "an integer from 1 to 100"),
                       help="compress each frame as a JPEG of this quality, like a video codec "
                            "(60 looks like the Halmstad clips); default: no compression")
    scene.add_argument("--start", type=_number(float, math.isfinite, "a finite number"),
                       default=0.0, metavar="S",
                       help="time of the first frame in the encounter, s; negative starts before "
                            "the encounter's initial positions (default: %(default)s)")
    scene.add_argument("--frames", type=_positive_int, default=60,
                       help="number of frames (default: %(default)s)")
    scene.add_argument("--fps", type=frame_rate, default=10.0,
                       help="frames per second (default: %(default)s)")
    scene.add_argument("--width", type=_positive_int, default=1024,
                       help="frame width, px (default: %(default)s)")
    scene.add_argument("--height", type=_positive_int, default=512,
                       help="frame height, px (default: %(default)s)")
    scene.add_argument("--hfov", type=field_of_view, default=60.0,
                       help="horizontal field of view, degrees (default: %(default)s)")
    scene.add_argument("--mount", choices=["ned", "body"], default="ned",
                       help="camera fixed looking north (ned) or to the own aircraft's nose "
                            "(body) (default: %(default)s)")
    scene.add_argument("--seed", type=_non_negative_int, default=0,
                       help="seed of the clouds and the sensor noise (default: %(default)s)")
    scene.add_argument("--out", type=Path, default=Path("lanner-out/scene"),
                       help="output folder: frames/, truth.jsonl and scene.json; an older "
                            "scene there is replaced when the new one is complete (default: "
                            "%(default)s)")
    scene.set_defaults(handler=_scene)
    evaluate = commands.add_parser("eval", help="measure the detector on renders and real clips")
    evaluate.add_argument("--suite", choices=["small", "full"], default="small",
                          help="small (512x256: 2 encounters x 2 cloud levels, 2 steady targets "
                               "x 2 skies, one empty sky; 2 real clips) or full (1024x512: 4 x 4 "
                               "encounters, head-on from 4 km, 5 steady target sizes x 7 skies, "
                               "20 empty skies; every real clip); docs/eval.md (default: "
                               "%(default)s)")
    evaluate.add_argument("--real", type=Path,
                          help="real data folder with halmstad/ and aot/ (default: ../shared beside "
                               "the checkout, when present and neither --halmstad nor --aot is "
                               "given)")
    evaluate.add_argument("--seed", type=_non_negative_int, default=0,
                          help="seed of the renders' clouds and noise (default: %(default)s)")
    evaluate.add_argument("--board", choices=sorted(TARGETS),
                          help="measure the detector as this board runs it: its build's sizes "
                               "and default configuration (renders shrunk to its frame size)")
    evaluate.add_argument("--out", type=Path, default=Path("lanner-out/eval"),
                          help="output folder: report.json and plots (default: %(default)s)")
    evaluate.add_argument("--halmstad", metavar="PATH_OR_URL",
                          help="a folder in the Halmstad data set's layout (NAME.mp4 with "
                               "NAME_LABELS.csv beside it): all its clips; a path or an fsspec URL")
    evaluate.add_argument("--aot", metavar="PATH_OR_URL",
                          help="a root in the AOT data set's layout (ImageSets/groundtruth.json, "
                               "Images/FLIGHT/*.png): every flight of its ground truth; a path or "
                               "an fsspec URL")
    evaluate.add_argument("--downscale", type=_positive_int, default=1, metavar="N",
                          help="shrink --aot frames N times in width and height, e.g. AOT's "
                               "2448x2048 with N=2 (default: %(default)s)")
    evaluate.add_argument("--no-render", action="store_true",
                          help="leave out the rendered suite (real data only)")
    evaluate.add_argument("--workers", type=_non_negative_int, metavar="N",
                          help="worker processes of the local Dask cluster that eval starts "
                               "(default: one per core, at most one per unit); 0 runs every unit "
                               "in this process, one after another")
    evaluate.add_argument("--cluster", metavar="ADDRESS",
                          help="run on an existing Dask cluster instead, given its scheduler's "
                               "address (e.g. tcp://host:8786); its workers need lanner installed")
    evaluate.add_argument("--resume", action="store_true",
                          help="keep the results of units already in OUT/units/ from a run with "
                               "the same arguments, and run only the others")
    evaluate.set_defaults(handler=_eval)
    config = commands.add_parser(
        "config", help="print a board's build and default configuration as JSON (a --config file)")
    config.add_argument("--board", choices=sorted(TARGETS),
                        help="the board (default: the default build of the golden and sim backends)")
    config.set_defaults(handler=_config)
    bench = commands.add_parser("bench", help="speed of each backend on 2200x1100 frames")
    bench.add_argument("--json", action="store_true", help="one JSON object on stdout")
    bench.add_argument("--seconds", type=_positive_float, default=3.0,
                       help="least time per figure (default: %(default)s)")
    bench.set_defaults(handler=_bench)
    resources = commands.add_parser(
        "resources", help="synthesise each kernel alone for the ECP5 and print its cells (JSON lines)")
    resources.add_argument("--max-width", type=_positive_int, default=2304, help="frame width (default: %(default)s)")
    resources.add_argument("--max-roi", type=_positive_int, default=128, help="ROI side (default: %(default)s)")
    resources.add_argument("--board", choices=sorted(TARGETS),
                           help="instead: the top at this board's sizes, block by block "
                                "(LUT4 includes two per carry cell)")
    resources.set_defaults(handler=_resources)
    build = commands.add_parser(
        "build", help="bitstream and resource/timing report for a board (exit 1: timing or budget missed)")
    build.add_argument("--board", choices=sorted(TARGETS), default="cynthion",
                       help="board (default: %(default)s)")
    build.add_argument("--out", type=Path,
                       help="output folder (default: lanner-out/build/BOARD)")
    build.add_argument("--no-budget", action="store_true",
                       help="do not fail when the design exceeds the board's data-sheet budget "
                            "(timing still counts)")
    build.add_argument("--seed", type=_positive_int,
                       help="nextpnr's placement seed (default: the board's, docs/hardware.md); "
                            "timing and routing time vary with it")
    build.set_defaults(handler=_build)
    return parser


def main(argv=None):
    """Run one ``lanner`` command; its exit code.

    Ctrl-C and SIGTERM, from the first line on (imports included), end it with one line and
    128 + the signal's number (``lanner.host.stop``); an output path that cannot be written is
    one line and 1.
    """
    import signal
    import threading

    command = next((a for a in (sys.argv[1:] if argv is None else argv)
                    if not a.startswith("-")), None)
    name = f"lanner {command}" if command else "lanner"
    main_thread = threading.current_thread() is threading.main_thread()
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} \
        if main_thread else {}
    try:
        from . import stop
        if main_thread:
            stop.install()
        args = _parser().parse_args(argv)
        return args.handler(args)
    except KeyboardInterrupt as interrupt:
        print(f"{name}: interrupted ({getattr(interrupt, 'name', 'SIGINT')})", file=sys.stderr)
        return getattr(interrupt, "exit_code", 130)
    except OSError as error:
        # An output path that cannot be written (a file where a folder should be, no permission,
        # a full disk): the user's to fix, so one line, not a traceback.
        where = f"{error.filename}: " if error.filename else ""
        why = "a file is where a folder should be" \
            if isinstance(error, (FileExistsError, NotADirectoryError)) else error.strerror or error
        print(f"{name}: error: {where}{why}", file=sys.stderr)
        return 1
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)


if __name__ == "__main__":
    sys.exit(main())
