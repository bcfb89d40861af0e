"""Command line of the qmap client: ``python3 -m qmap_client COMMAND ...``.

Exit codes (also in clients/README.md):
  0  success
  1  a job failed or was cancelled (batch: at least one mesh failed)
  2  usage error, or a local file that cannot be read or written
  3  the server refused the request (bad option, unreadable or invalid mesh,
     unknown job, result not ready: HTTP 400/404/409/413/415/422)
  4  authentication failed (HTTP 401: missing or unknown API key)
  5  the server cannot be reached or is unavailable (network, 5xx, 429/503
     after the retries)
  6  --wait-timeout passed before the job ended (the job keeps running)
  130 interrupted (Ctrl-C); a job being waited for is cancelled
"""

import argparse
import concurrent.futures
import json
import os
import sys
import threading
import time

from . import errors
from ._version import __version__
from .client import Client, write_atomic

EXIT_OK = 0
EXIT_JOB_FAILED = 1
EXIT_USAGE = 2
EXIT_REJECTED = 3
EXIT_AUTH = 4
EXIT_UNAVAILABLE = 5
EXIT_TIMEOUT = 6
EXIT_INTERRUPTED = 130

MESH_EXTENSIONS = (".obj", ".drc", ".off", ".ply", ".stl")

# (flag, option name, type, help)
REMESH_OPTIONS = (
    ("--base-quads", "base_quads", int,
     "number of quads of the base domain (excludes --max-extraordinary)"),
    ("--max-extraordinary", "max_extraordinary", int,
     "stop simplifying at this many extraordinary vertices (excludes --base-quads)"),
    ("--base-tolerance", "base_tolerance", float,
     "with neither of the above: stop when the base domain deviates by more than this "
     "fraction of the bounding-box diagonal, (0, 1] (server default 0.1)"),
    ("--extraordinary-goal", "extraordinary_goal", int,
     "with neither of the first two: where the domain first deviates with more extraordinary "
     "vertices than this, simplify on where it does not deviate yet, toward this many "
     "(-1: off, the server default)"),
    ("--target-vertices", "target_vertices", int,
     "about this many vertices in the remesh (server default 10000)"),
    ("--level", "level", int,
     "split every base quad into a 2^L x 2^L grid instead, 0..16 (0: use --target-vertices)"),
    ("--feature-angle", "feature_angle", float,
     "keep edges sharper than this dihedral angle in degrees, [0, 180) (0: off)"),
    ("--keyframe-distance", "keyframe_distance", float,
     "keyframe spacing, fraction of the bounding-box diagonal, (0, 1] (server default 0.01)"),
)


class UsageError(Exception):
    pass


def _exit_code(exc):
    if isinstance(exc, errors.JobError):
        return EXIT_JOB_FAILED
    if isinstance(exc, errors.WaitTimeoutError):
        return EXIT_TIMEOUT
    if isinstance(exc, errors.AuthError):
        return EXIT_AUTH
    if isinstance(exc, (errors.ConnectionFailedError, errors.UnavailableError)):
        return EXIT_UNAVAILABLE
    if isinstance(exc, errors.ApiError):
        return EXIT_REJECTED
    if isinstance(exc, (UsageError, OSError, ValueError)):
        return EXIT_USAGE
    return EXIT_JOB_FAILED


def _hint(exc, args):
    if isinstance(exc, errors.AuthError):
        return "pass --api-key KEY or set QMAP_API_KEY (the server runs with --api-keys)"
    if isinstance(exc, errors.ConnectionFailedError) and "TLS with" in str(exc):
        return None
    if isinstance(exc, errors.ConnectionFailedError):
        return "is qmap-server running at %s? Set QMAP_URL or pass --url" % _url(args)
    if isinstance(exc, errors.WaitTimeoutError):
        return "the job goes on: see it with 'python3 -m qmap_client status ID'"
    return None


def _url(args):
    return getattr(args, "url", None) or os.environ.get("QMAP_URL") or "http://127.0.0.1:8080"


def _say(args, text):
    if not args.quiet:
        print("qmap: " + text, file=sys.stderr, flush=True)


def _error(args, exc):
    print("qmap: error: %s" % (exc,), file=sys.stderr, flush=True)
    hint = _hint(exc, args)
    if hint:
        print("qmap: hint: " + hint, file=sys.stderr, flush=True)
    return _exit_code(exc)


def _options(args):
    options = {}
    for _flag, name, _type, _help in REMESH_OPTIONS:
        value = getattr(args, name, None)
        if value is not None:
            options[name] = value
    for item in getattr(args, "option", None) or []:
        if "=" not in item:
            raise UsageError("--option needs NAME=VALUE, got %r" % item)
        name, value = item.split("=", 1)
        options[name.strip()] = value.strip()
    return options


class ProgressBar:
    """A one-line bar on a terminal; on anything else, one line per stage."""

    WIDTH = 30

    def __init__(self, label, stream=None, enabled=True):
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.last = None
        self.drawn = False

    def __call__(self, info):
        if not self.enabled:
            return
        state = info.get("status", "?")
        stage = info.get("stage") or ""
        fraction = info.get("progress")
        try:
            fraction = min(1.0, max(0.0, float(fraction)))
        except (TypeError, ValueError):
            fraction = 0.0
        if self.tty:
            filled = int(round(fraction * self.WIDTH))
            bar = "#" * filled + "-" * (self.WIDTH - filled)
            what = stage if state == "running" and stage else state
            self.stream.write("\r%s [%s] %3d%% %-12s" % (self.label, bar, int(fraction * 100), what))
            self.stream.flush()
            self.drawn = True
        else:
            key = (state, stage)
            if key != self.last:
                self.last = key
                self.stream.write("qmap: %s: %s%s\n" % (self.label, state, " (%s)" % stage if stage else ""))
                self.stream.flush()

    def close(self):
        if self.tty and self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


def _client(args):
    return Client(url=args.url, api_key=args.api_key, timeout=args.timeout, retries=args.retries)


def _result_format(args, out_path):
    if args.format:
        return args.format
    return "drc" if str(out_path).lower().endswith(".drc") else "obj"


# -- commands -----------------------------------------------------------------

def cmd_remesh(args):
    if not os.path.isfile(args.input):
        raise UsageError("no such file: %s" % args.input)
    client = _client(args)
    options = _options(args)
    fmt = _result_format(args, args.output)
    job = client.submit(args.input, **options)
    _say(args, "job %s queued for %s" % (job.id, args.input))
    bar = ProgressBar(os.path.basename(args.input), enabled=not args.quiet and not args.no_progress)
    try:
        try:
            info = job.wait(progress=bar, timeout=args.wait_timeout)
        finally:
            bar.close()
    except KeyboardInterrupt:
        try:
            job.cancel()
            _say(args, "interrupted: job %s cancelled" % job.id)
        except errors.QmapError as e:
            _say(args, "interrupted; cancelling job %s failed: %s" % (job.id, e))
        return EXIT_INTERRUPTED
    write_atomic(args.output, job.result(fmt))
    metrics = job.metrics()
    if args.metrics:
        write_atomic(args.metrics, (json.dumps(metrics, indent=2) + "\n").encode())
    if args.base:
        write_atomic(args.base, job.base())
    elapsed = _job_seconds(info)
    _say(args, "wrote %s%s%s" % (
        args.output,
        " and %s" % args.metrics if args.metrics else "",
        " in %.1f s" % elapsed if elapsed is not None else ""))
    if not args.quiet:
        print(_format_table([_summary_row(os.path.basename(args.input), "ok", metrics, elapsed)]),
              file=sys.stderr)
        for w in metrics.get("warnings") or []:
            print("qmap: warning: %s" % w, file=sys.stderr)
    return EXIT_OK


def _job_seconds(info):
    metrics_seconds = None
    for a, b in (("started_at", "finished_at"), ("created_at", "finished_at")):
        if info.get(a) and info.get(b):
            t0, t1 = _parse_time(info[a]), _parse_time(info[b])
            if t0 is not None and t1 is not None:
                return max(0.0, t1 - t0)
    return metrics_seconds


def _parse_time(value):
    if isinstance(value, (int, float)):
        return float(value)
    try:
        from datetime import datetime
        text = str(value).replace("Z", "+00:00")
        return datetime.fromisoformat(text).timestamp()
    except ValueError:
        return None


def _summary_row(name, state, metrics, seconds=None):
    m = metrics or {}
    ev = (m.get("extraordinary_vertices") or {}).get("total")
    sj = m.get("scaled_jacobian") or {}
    ang = m.get("angle_deg") or {}
    if seconds is None:
        seconds = m.get("seconds")

    def num(v, fmt):
        return fmt % v if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"
    return [name, state, num(seconds, "%.1f"), num(m.get("vertices"), "%d"),
            num(m.get("faces"), "%d"), num(ev, "%d"), num(sj.get("median"), "%.3f"),
            num(sj.get("min"), "%.3f"), num(sj.get("inverted"), "%d"),
            num(ang.get("stddev"), "%.1f"), num(m.get("hausdorff_over_diag"), "%.4f")]


SUMMARY_HEADER = ["mesh", "status", "seconds", "vertices", "faces", "extraord.", "SJ median",
                  "SJ min", "inverted", "angle sd", "Hausdorff/dB"]


def _format_table(rows, header=SUMMARY_HEADER):
    table = [header] + rows
    widths = [max(len(str(r[i])) for r in table) for i in range(len(header))]
    lines = []
    for k, r in enumerate(table):
        cells = [str(c).ljust(w) if i < 2 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths))]
        lines.append("  ".join(cells).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _batch_inputs(in_dir, extensions):
    names = sorted(n for n in os.listdir(in_dir)
                   if os.path.isfile(os.path.join(in_dir, n))
                   and os.path.splitext(n)[1].lower() in extensions)
    stems = {}
    for n in names:
        stems.setdefault(os.path.splitext(n)[0], []).append(n)
    plan = []
    for n in names:
        stem = os.path.splitext(n)[0]
        out_stem = stem if len(stems[stem]) == 1 else n.replace(".", "_")
        plan.append((n, out_stem))
    return plan


def cmd_batch(args):
    if not os.path.isdir(args.in_dir):
        raise UsageError("no such folder: %s" % args.in_dir)
    if args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    extensions = tuple(e if e.startswith(".") else "." + e
                       for e in (args.ext.split(",") if args.ext else MESH_EXTENSIONS))
    extensions = tuple(e.lower() for e in extensions)
    plan = _batch_inputs(args.in_dir, extensions)
    if not plan:
        raise UsageError("no %s files in %s" % ("/".join(extensions), args.in_dir))
    os.makedirs(args.out_dir, exist_ok=True)
    fmt = args.format or "obj"
    client = _client(args)
    options = _options(args)
    active = {}
    warnings = {}
    lock = threading.Lock()
    total = len(plan)
    done_count = [0]

    def report(name, text):
        with lock:
            done_count[0] += 1
            if not args.quiet:
                print("qmap: [%d/%d] %s: %s" % (done_count[0], total, name, text),
                      file=sys.stderr, flush=True)

    def one(name, out_stem):
        src = os.path.join(args.in_dir, name)
        out = os.path.join(args.out_dir, "%s.%s" % (out_stem, fmt))
        metrics_path = os.path.join(args.out_dir, "%s.metrics.json" % out_stem)
        if not args.force and os.path.isfile(out) and os.path.isfile(metrics_path):
            try:
                with open(metrics_path) as f:
                    metrics = json.load(f)
                report(name, "already done (%s)" % out)
                return _summary_row(name, "skipped", metrics), None
            except (OSError, ValueError):
                pass  # unreadable metrics: do it again
        started = time.monotonic()
        try:
            job = client.submit(src, **options)
            with lock:
                active[name] = job
            info = job.wait(timeout=args.wait_timeout)
            write_atomic(out, job.result(fmt))
            metrics = job.metrics()
            if args.base:
                write_atomic(os.path.join(args.out_dir, "%s.base.obj" % out_stem), job.base())
            # The metrics file is written last: it marks the mesh as done.
            write_atomic(metrics_path, (json.dumps(metrics, indent=2) + "\n").encode())
            seconds = _job_seconds(info)
            if seconds is None:
                seconds = time.monotonic() - started
            report(name, "ok (%s, %.1f s)" % (out, seconds))
            with lock:
                for w in metrics.get("warnings") or []:
                    warnings.setdefault(w, []).append(name)
            return _summary_row(name, "ok", metrics, seconds), None
        except Exception as e:  # one mesh's failure must not stop the batch
            report(name, "FAILED: %s" % e)
            return _summary_row(name, "FAILED", None), (name, e)
        finally:
            with lock:
                active.pop(name, None)

    rows, failures = [], []
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs)
    try:
        futures = [pool.submit(one, n, s) for n, s in plan]
        for f in futures:
            row, failure = f.result()
            rows.append(row)
            if failure:
                failures.append(failure)
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        with lock:
            running = list(active.values())
        for job in running:
            try:
                job.cancel()
            except errors.QmapError:
                pass
        _say(args, "interrupted: %d running job%s cancelled" % (len(running), "" if len(running) == 1 else "s"))
        return EXIT_INTERRUPTED
    pool.shutdown(wait=True)
    print(_format_table(rows))
    ok = sum(1 for r in rows if r[1] == "ok")
    skipped = sum(1 for r in rows if r[1] == "skipped")
    print("%d done, %d skipped (already done), %d failed" % (ok, skipped, len(failures)))
    if not args.quiet:
        for w, names in warnings.items():
            print("qmap: warning (%s): %s" % (", ".join(sorted(names)), w), file=sys.stderr)
    for name, e in failures:
        print("qmap: %s: %s" % (name, e), file=sys.stderr)
    return EXIT_JOB_FAILED if failures else EXIT_OK


def _describe_job(info):
    lines = ["id:        %s" % info.get("id")]
    state = info.get("status")
    progress = info.get("progress")
    line = "status:    %s" % state
    if info.get("stage"):
        line += " (%s)" % info["stage"]
    if isinstance(progress, (int, float)) and state in ("queued", "running"):
        line += " %d%%" % int(progress * 100)
    lines.append(line)
    for key in ("created_at", "started_at", "finished_at"):
        if info.get(key):
            lines.append("%-10s %s" % (key.split("_")[0] + ":", info[key]))
    inp = info.get("input") or {}
    if inp:
        lines.append("input:     %s, %s vertices, %s faces" % (inp.get("format", "?"), inp.get("vertices", "?"),
                                                             inp.get("faces", "?")))
    if info.get("options"):
        lines.append("options:   %s" % json.dumps(info["options"], sort_keys=True))
    err = info.get("error") or {}
    if err:
        lines.append("error:     %s: %s" % (err.get("code"), err.get("message")))
    return "\n".join(lines)


def cmd_status(args):
    info = _client(args).job(args.id).status()
    print(json.dumps(info, indent=2) if args.json else _describe_job(info))
    return EXIT_OK


def cmd_wait(args):
    job = _client(args).job(args.id)
    bar = ProgressBar(args.id[:12], enabled=not args.quiet and not args.no_progress)
    try:
        info = job.wait(progress=bar, timeout=args.wait_timeout)
    finally:
        bar.close()
    print(json.dumps(info, indent=2) if args.json else _describe_job(info))
    return EXIT_OK


def cmd_cancel(args):
    job = _client(args).job(args.id)
    answer = job.cancel()
    if isinstance(answer, dict) and answer.get("status"):
        print("job %s %s" % (args.id, answer["status"]))
    else:
        print("job %s deleted" % args.id)
    return EXIT_OK


def cmd_download(args):
    job = _client(args).job(args.id)
    if args.what == "result":
        data = job.result(_result_format(args, args.output))
    elif args.what == "base":
        data = job.base()
    else:
        data = (json.dumps(job.metrics(), indent=2) + "\n").encode()
    if args.output == "-":
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
    else:
        write_atomic(args.output, data)
        _say(args, "wrote %s" % args.output)
    return EXIT_OK


def cmd_jobs(args):
    client = _client(args)
    rows = []
    for job in client.jobs(status=args.status, limit=args.limit):
        info = job.info
        if args.json:
            print(json.dumps(info, sort_keys=True))
            continue
        inp = info.get("input") or {}
        progress = info.get("progress")
        rows.append([info.get("id", ""), info.get("status", ""), info.get("stage") or "",
                     "%d%%" % int(progress * 100) if isinstance(progress, (int, float)) else "",
                     str(inp.get("faces", "")), info.get("created_at", "") or ""])
    if not args.json:
        if rows:
            header = ["id", "status", "stage", "progress", "faces", "created"]
            table = [header] + rows
            widths = [max(len(r[i]) for r in table) for i in range(len(header))]
            for k, r in enumerate(table):
                print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
        else:
            print("no jobs")
    return EXIT_OK


def cmd_health(args):
    client = _client(args)
    alive, ready = client.health(), client.ready()
    print("%s: %s, %s" % (client.url, "alive" if alive else "not answering",
                          "ready" if ready else "not ready"))
    return EXIT_OK if alive and ready else EXIT_UNAVAILABLE


# -- parser -------------------------------------------------------------------

def _connection_options(parser, suppress):
    default = argparse.SUPPRESS if suppress else None
    g = parser.add_argument_group("server")
    g.add_argument("--url", default=default,
                   help="server URL (default: $QMAP_URL or http://127.0.0.1:8080)")
    g.add_argument("--api-key", default=default, help="API key (default: $QMAP_API_KEY)")
    g.add_argument("--timeout", type=float, default=argparse.SUPPRESS if suppress else 60.0,
                   help="seconds per network operation (default 60)")
    g.add_argument("--retries", type=int, default=argparse.SUPPRESS if suppress else 5,
                   help="retries after network failures and 429/503 (default 5)")
    g.add_argument("-q", "--quiet", action="store_true",
                   default=argparse.SUPPRESS if suppress else False,
                   help="no progress or messages on stderr, only errors")


def _remesh_options(parser):
    g = parser.add_argument_group("remesh options (server defaults when not given)")
    for flag, name, typ, text in REMESH_OPTIONS:
        g.add_argument(flag, dest=name, type=typ, metavar="N" if typ is int else "X", help=text)
    g.add_argument("-O", "--option", action="append", metavar="NAME=VALUE",
                   help="any other server option, passed as is (repeatable)")


def build_parser():
    parser = argparse.ArgumentParser(
        prog="python3 -m qmap_client",
        description="Client of the qmap quad-remeshing server.",
        epilog="Exit codes: 0 ok, 1 job failed, 2 usage or local file, 3 request refused, "
               "4 authentication, 5 server unreachable or unavailable, 6 wait timeout, "
               "130 interrupted.")
    parser.add_argument("--version", action="version", version="qmap_client " + __version__)
    _connection_options(parser, suppress=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("remesh", help="remesh one file and download the result")
    p.add_argument("input", help="a mesh: OBJ or Draco (.drc); the server also reads OFF, PLY, STL")
    p.add_argument("-o", "--output", required=True, help="where to write the remesh (.obj or .drc)")
    p.add_argument("--format", choices=("obj", "drc"), help="result format (default: from -o's extension)")
    p.add_argument("--metrics", metavar="M.json", help="also write the metrics JSON here")
    p.add_argument("--base", metavar="BASE.obj", help="also write the base domain here")
    p.add_argument("--wait-timeout", type=float, metavar="S", help="give up waiting after S seconds")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _remesh_options(p)
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_remesh)

    p = sub.add_parser("batch", help="remesh every mesh of a folder, concurrently")
    p.add_argument("in_dir", help="folder of meshes (.obj, .drc, .off, .ply, .stl)")
    p.add_argument("out_dir", help="folder for NAME.obj (or .drc) and NAME.metrics.json")
    p.add_argument("-j", "--jobs", type=int, default=4, help="jobs in flight at once (default 4)")
    p.add_argument("--format", choices=("obj", "drc"), help="result format (default obj)")
    p.add_argument("--base", action="store_true", help="also write NAME.base.obj")
    p.add_argument("--ext", metavar="EXT[,EXT]", help="file extensions to take (default obj,drc,off,ply,stl)")
    p.add_argument("--force", action="store_true", help="redo meshes whose outputs exist")
    p.add_argument("--wait-timeout", type=float, metavar="S", help="give up on a job after S seconds")
    _remesh_options(p)
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_batch)

    p = sub.add_parser("status", help="show a job")
    p.add_argument("id")
    p.add_argument("--json", action="store_true", help="the job record as JSON")
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("wait", help="wait for a job to end")
    p.add_argument("id")
    p.add_argument("--json", action="store_true", help="the job record as JSON")
    p.add_argument("--wait-timeout", type=float, metavar="S", help="give up after S seconds")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_wait)

    p = sub.add_parser("download", help="download a finished job's result, base or metrics")
    p.add_argument("id")
    p.add_argument("what", nargs="?", choices=("result", "base", "metrics"), default="result")
    p.add_argument("-o", "--output", required=True, help="file to write, or - for stdout")
    p.add_argument("--format", choices=("obj", "drc"), help="result format (default: from -o)")
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_download)

    p = sub.add_parser("cancel", help="cancel a queued or running job (delete a finished one)")
    p.add_argument("id")
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_cancel)

    p = sub.add_parser("jobs", help="list your jobs, newest first")
    p.add_argument("--status", choices=("queued", "running", "succeeded", "failed", "cancelled"))
    p.add_argument("--limit", type=int, help="at most this many")
    p.add_argument("--json", action="store_true", help="one JSON record per line")
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_jobs)

    p = sub.add_parser("health", help="is the server alive and ready?")
    _connection_options(p, suppress=True)
    p.set_defaults(func=cmd_health)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("qmap: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (errors.QmapError, UsageError, OSError, ValueError) as e:
        return _error(args, e)


if __name__ == "__main__":
    sys.exit(main())
