"""``bt-manip view``: the Rerun recording of a finished run, to a file, a viewer or a browser.

::

    bt-manip view RUN_DIR --rrd FILE.rrd     # write the recording (as `run --rerun` does)
    bt-manip view RUN_DIR                    # spawn the native viewer (needs a display)
    bt-manip view RUN_DIR --serve            # web viewer on http://127.0.0.1:PORT only

The recording is built by :func:`bt_manip.episodes.recording.log_episode` from the run
directory (``docs/visualisation.md``). Without a display (no ``DISPLAY`` / ``WAYLAND_DISPLAY``)
and without ``--serve`` it prints one line saying how to open the recording and exits 1.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

PROG = "bt-manip"


def has_display() -> bool:
    """Whether a native viewer window can open here (X11 or Wayland; always on macOS/Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_view(args: argparse.Namespace) -> int:
    """Handler of ``bt-manip view``."""
    from bt_manip.episodes import recording

    recording.import_rerun()
    run_dir = Path(args.run_dir)
    if args.rrd is not None and not str(args.rrd).endswith(".rrd"):
        raise ValueError(f"--rrd {args.rrd}: the recording file must end in .rrd")
    if args.rrd is not None and args.serve:
        raise ValueError("give --rrd (write a file) or --serve (web viewer), not both")
    if not 0 < args.rate <= 1000:
        raise ValueError(f"--rate must be in (0, 1000] Hz, got {args.rate:g}")
    if not 1 <= args.port <= 65535:
        raise ValueError(f"--port must be in 1..65535, got {args.port}")
    recording.read_run(run_dir)  # a bad directory is reported before anything starts
    if args.rrd is not None:
        saved = recording.save_recording(run_dir, args.rrd, args.rate)
        print(
            f"wrote {saved['path']} ({saved['bytes'] / 1e6:.1f} MB); "
            f"open it with `rerun {saved['path']}`"
        )
        return 0
    if args.serve:
        return _serve(run_dir, args)
    if not has_display():
        print(
            f"{PROG}: no display here (DISPLAY and WAYLAND_DISPLAY unset): write the recording "
            f"with `{PROG} view {run_dir} --rrd FILE.rrd` and open it with `rerun FILE.rrd` "
            "where there is one, or pass --serve and open "
            f"http://127.0.0.1:{args.port} (e.g. over ssh -L)",
            file=sys.stderr,
        )
        return 1
    rec = recording.new_recording(run_dir)
    rec.spawn(default_blueprint=recording.blueprint())
    recording.log_episode(rec, run_dir, args.rate)
    rec.flush()
    print(f"sent {run_dir} to the Rerun viewer")
    return 0


def _serve(run_dir: Path, args: argparse.Namespace) -> int:
    """Write the recording to a temporary file and serve it with the web viewer on 127.0.0.1
    until interrupted (the Rerun binary: ``rerun FILE --serve-web --bind 127.0.0.1``)."""
    from bt_manip.episodes import recording

    with tempfile.TemporaryDirectory(prefix="bt-manip-view-") as scratch:
        path = Path(scratch) / f"{run_dir.resolve().name}.rrd"
        recording.save_recording(run_dir, path, args.rate)
        command = [
            recording.rerun_executable(),
            str(path),
            "--serve-web",
            "--bind",
            "127.0.0.1",
            "--web-viewer-port",
            str(args.port),
            "--port",
            str(args.grpc_port),
        ]
        grpc = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{args.grpc_port}%2Fproxy"
        print(
            f"serving {run_dir} at http://127.0.0.1:{args.port}/?url={grpc} (localhost only); "
            "Ctrl-C stops it",
            flush=True,
        )
        try:
            return subprocess.call(command)
        except KeyboardInterrupt:
            return 0


def register(subparsers: Any) -> None:
    """Add ``view`` to ``subparsers`` (from ``add_subparsers``)."""
    view = subparsers.add_parser(
        "view", help="Rerun recording of a finished run: a file, the viewer, or the web viewer"
    )
    view.add_argument("run_dir", metavar="RUN_DIR", help="a directory written by `bt-manip run`")
    view.add_argument("--rrd", metavar="FILE.rrd", help="write the recording to this file")
    view.add_argument(
        "--serve",
        action="store_true",
        help="serve the web viewer on 127.0.0.1 (localhost only) until Ctrl-C",
    )
    view.add_argument(
        "--port", type=int, default=9090, help="web viewer port with --serve (default 9090)"
    )
    view.add_argument(
        "--grpc-port", type=int, default=9876, help="data port with --serve (default 9876)"
    )
    view.add_argument(
        "--rate",
        type=float,
        default=100.0,
        help="sample rate of the animation and plots in Hz of simulation time (default 100)",
    )
    view.set_defaults(func=cmd_view)
