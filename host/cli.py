"""The ``lanner`` command line."""

import argparse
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


_positive_int = _number(int, lambda value: value >= 1, "a positive integer")
_positive_float = _number(float, lambda value: 0 < value < float("inf"), "a positive number")
_field_of_view = _number(float, lambda value: 0 < value < 180, "between 0 and 180 degrees")


def _demo(args):
    from .demo import DemoError, run_demo

    try:
        summary = run_demo(args.out)
    except DemoError as error:
        print(f"lanner demo: error: {error}", file=sys.stderr)
        return 1
    return 0 if summary["agree"] else 2


def _run(args):
    import collections
    import itertools
    import json

    import cv2

    from ..golden.gray import gray as golden_gray
    from ..golden.protocol import Error
    from ..golden.sarse import CameraModel
    from .annotate import VideoAnnotator
    from .estimate import LEVEL, ThreatEstimator, find_scenario
    from .frames import InputError, open_frames
    from .session import ProtocolError, Session
    from .transport import TransportError, open_transport

    video, count = None, 0
    if args.backend == "sim":
        from ..sim.fast import is_built
        if not is_built():
            print("lanner run: building the gateware top with Verilator (once; a few minutes)",
                  file=sys.stderr)
    try:
        transport = open_transport(args.backend)
    except TransportError as error:
        print(f"lanner run: error: {error}", file=sys.stderr)
        return 2
    try:
        scenario = find_scenario(args.input)
        frames_path = Path(args.input)
        if scenario and frames_path.resolve() == scenario.folder.resolve():
            frames_path = scenario.folder / "frames"
        source = open_frames(frames_path, fps=args.fps or (scenario.fps if scenario else None))
        hfov = args.hfov if args.hfov is not None else (scenario.camera.hfov if scenario else None)
        if hfov is None:
            print("lanner run: no --hfov: no bearing, range or collision risk", file=sys.stderr)
        ownship = scenario.ownship if scenario else []
        # Frames go out through the protocol while their records come back a few frames later.
        sent = collections.deque()

        def frames():
            for frame in source:
                if args.downscale > 1:
                    height, width = frame.shape[:2]
                    size = (max(1, width // args.downscale), max(1, height // args.downscale))
                    frame = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
                sent.append(frame)
                # Gray here is the golden twin of the device's conversion: the same records.
                yield golden_gray(frame) if args.pixels == "gray" and frame.ndim == 3 else frame

        horizons = itertools.chain(
            (None if own["horizon"] is None else own["horizon"] // args.downscale
             for own in ownship), itertools.repeat(None))

        session, threat = Session(transport), None
        session.configure()
        video = VideoAnnotator(args.video, source.fps) if args.video else None
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w") as out:
            for n, result in enumerate(session.run(frames(), horizons)):
                frame = sent.popleft()
                own = ownship[n] if n < len(ownship) else LEVEL
                record = result.as_json()
                if hfov is not None:
                    record["bearing_deg"] = _bearing(record, frame.shape[1], hfov)
                    if threat is None:
                        camera = CameraModel(frame.shape[1], frame.shape[0], hfov)
                        threat = ThreatEstimator(camera, source.fps or 10.0, args.filter)
                    record.update(threat.step(record, own))
                out.write(json.dumps(record) + "\n")
                if video:
                    video.add(frame, record)
                count = n + 1
                _progress(count, source.count)
    except (InputError, ProtocolError, TransportError) as error:
        _progress_end()
        kept = (f"; the {count} frame{'s' * (count > 1)} before it "
                f"{'are' if count > 1 else 'is'} in {args.out}") if count else ""
        hint = " (--downscale shrinks frames to fit)" \
            if getattr(error, "rejected", None) is Error.OVERSIZE else ""
        print(f"lanner run: error: {error}{hint}{kept}", file=sys.stderr)
        return 1
    finally:
        transport.close()
        if video:
            video.close()
    _progress_end()
    print(f"lanner run: {count} frames, results in {args.out}"
          + (f", annotated video {args.video}" if args.video else ""), file=sys.stderr)
    return 0


def _bearing(record, width, hfov):
    """Horizontal angle of the detection from the optical axis, degrees (pinhole camera)."""
    import math
    if record["x"] is None:
        return None
    focal = (width / 2) / math.tan(math.radians(hfov) / 2)
    return math.degrees(math.atan((record["x"] - (width - 1) / 2) / focal))


def _progress(done, total):
    if sys.stderr.isatty():
        text = f"{done}/{total}" if total else f"{done}"
        print(f"\rframe {text}", end="", file=sys.stderr, flush=True)


def _progress_end():
    if sys.stderr.isatty():
        print(file=sys.stderr)


def _scene(args):
    from .scene import Camera, write_scene

    try:
        camera = Camera(args.width, args.height, args.hfov, args.mount)
        out = write_scene(args.out, args.encounter, camera, args.frames, args.fps, args.clouds,
                          args.seed)
    except ValueError as error:
        print(f"lanner scene: error: {error}", file=sys.stderr)
        return 2
    print(f"lanner scene: {args.frames} frames in {out / 'frames'}, truth in {out / 'truth.jsonl'}",
          file=sys.stderr)
    return 0


def _eval(args):
    from .evaluate import evaluate_aot, evaluate_halmstad, evaluate_rendered, targets, write_report

    if args.real and not ((args.real / "halmstad" / "dev" / "clips").is_dir()
                          or (args.real / "aot").is_dir()):
        print(f"lanner eval: error: {args.real}: holds neither halmstad/dev/clips/ nor aot/",
              file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)        # before minutes of work, not after
    rendered, frames = evaluate_rendered(args.suite, args.seed)
    report = {"rendered": rendered}
    real = args.real or _shared_data()
    if real is not None and (real / "halmstad" / "dev" / "clips").is_dir():
        limit = None if args.suite == "full" else 2
        per_clip = None if args.suite == "full" else 60
        report["halmstad_dev"], _ = evaluate_halmstad(real / "halmstad" / "dev" / "clips", limit,
                                                      per_clip)
    if real is not None and (real / "aot").is_dir():
        report["aot_false_alarms"] = evaluate_aot(real / "aot")
    report["targets"] = targets(rendered, frames, report.get("halmstad_dev"))
    write_report(args.out, report, frames)
    overall = rendered["overall"]
    print(f"lanner eval: rendered {overall['frames']} frames, detection rate "
          f"{overall['detection_rate']:.2f}, false alarms per frame "
          f"{overall['false_alarms_per_frame']:.2f}; goals met "
          f"{sum(t['met'] for t in report['targets'].values())} of {len(report['targets'])}; "
          f"report in {args.out / 'report.json'}", file=sys.stderr)
    return 0


def _bench(args):
    import json

    from ..sim.fast import ModelError
    from ..sim.runner import SimulationFailed
    from .bench import run_bench

    try:
        figures = run_bench(minimum_s=args.seconds)
    except (ModelError, SimulationFailed) as error:
        print(f"lanner bench: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(figures))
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
                for block, figures in blocks(Top(**build), "top", work).items():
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
    run = commands.add_parser(
        "run", help="detect and track in a video, an image or a folder of frames")
    run.add_argument("input", help="video file, image, or folder of frames (sorted by name)")
    run.add_argument("--backend", choices=["golden", "sim", "usb"], default="golden",
                     help="where the pipeline runs (default: %(default)s)")
    run.add_argument("--out", type=Path, default=Path("results.jsonl"),
                     help="results, one JSON object per frame (default: %(default)s)")
    run.add_argument("--hfov", type=_field_of_view,
                     help="horizontal field of view, degrees (adds bearing, range and collision "
                          "risk; a scene folder brings its own)")
    run.add_argument("--fps", type=_positive_float, help="frame rate of a frame folder")
    run.add_argument("--filter", choices=["ukf", "ekf"], default="ukf",
                     help="relative-state estimator for range and risk (default: %(default)s)")
    run.add_argument("--video", type=Path,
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
    run.set_defaults(handler=_run)
    from .scene import CLOUDS, ENCOUNTERS
    scene = commands.add_parser("scene", help="render an encounter with ground truth")
    scene.add_argument("--encounter", choices=sorted(ENCOUNTERS), default="head-on")
    scene.add_argument("--clouds", choices=CLOUDS, default="clear")
    scene.add_argument("--frames", type=_positive_int, default=60)
    scene.add_argument("--fps", type=_positive_float, default=10.0)
    scene.add_argument("--width", type=_positive_int, default=1024)
    scene.add_argument("--height", type=_positive_int, default=512)
    scene.add_argument("--hfov", type=_field_of_view, default=60.0, help="degrees (default: %(default)s)")
    scene.add_argument("--mount", choices=["ned", "body"], default="ned")
    scene.add_argument("--seed", type=int, default=0)
    scene.add_argument("--out", type=Path, default=Path("lanner-out/scene"))
    scene.set_defaults(handler=_scene)
    evaluate = commands.add_parser("eval", help="measure the detector on renders and real clips")
    evaluate.add_argument("--suite", choices=["small", "full"], default="small")
    evaluate.add_argument("--real", type=Path,
                          help="real data folder with halmstad/ and aot/ (default: ../shared beside "
                               "the checkout, when present)")
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--out", type=Path, default=Path("lanner-out/eval"))
    evaluate.set_defaults(handler=_eval)
    bench = commands.add_parser("bench", help="speed of each backend on 2200x1100 frames")
    bench.add_argument("--json", action="store_true", help="one JSON object on stdout")
    bench.add_argument("--seconds", type=_positive_float, default=3.0,
                       help="least time per figure (default: %(default)s)")
    bench.set_defaults(handler=_bench)
    from ..bitstream.boards import TARGETS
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
    build.add_argument("--seed", type=_positive_int, default=1,
                       help="nextpnr's placement seed (default: %(default)s); timing varies "
                            "with it (docs/hardware.md)")
    build.set_defaults(handler=_build)
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except KeyboardInterrupt:
        print("lanner: interrupted", file=sys.stderr)
        return 130
    except OSError as error:
        # An output path that cannot be written (a file where a folder should be, no permission,
        # a full disk): the user's to fix, so one line, not a traceback.
        where = f"{error.filename}: " if error.filename else ""
        why = "a file is where a folder should be" \
            if isinstance(error, (FileExistsError, NotADirectoryError)) else error.strerror or error
        print(f"lanner {args.command}: error: {where}{why}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
