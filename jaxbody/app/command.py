"""The ``jaxbody app`` command: its options (read when the command line is built, so no JAX here) and its run."""

from __future__ import annotations

__all__ = ["register", "run"]


def run(args) -> int:
    """Serve the app until Ctrl-C."""
    import time

    from jaxbody.app.server import BodyApp
    from jaxbody.model.file import load_model

    if args.model:
        model = load_model(args.model)
        models = {model.sex: model}
    else:
        models = {s: load_model(sex=s) for s in ("female", "male")}  # the trained ones, else the shipped ones
    app = BodyApp(models, host=args.host, port=args.port, environment_map=not args.no_environment_map,
                  allow_other_port=args.any_port, allowed_origins=tuple(args.allow_origin))
    print(f"jaxbody app: open {app.url} in a browser (Ctrl-C stops)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        app.stop()
    return 0


def register(sub) -> None:
    """Add ``jaxbody app`` to the command line's sub-parsers."""
    a = sub.add_parser("app", help="the interactive reshaping app in the browser (viser)")
    a.add_argument("--model", default=None, help="one model file (default: the cached default models)")
    a.add_argument("--host", default="127.0.0.1", help="address to bind (default: loopback only)")
    a.add_argument("--port", type=int, default=8080, help="the port to serve on")
    a.add_argument("--any-port", action="store_true", help="if --port is busy, take the next free one")
    a.add_argument("--allow-origin", action="append", default=[], metavar="URL",
                   help="a page address other than the app's own that may connect (a reverse proxy's, e.g. "
                        "https://bodies.example.com); the app then also answers to that address's host; repeatable")
    a.add_argument("--no-environment-map", action="store_true", help="plain lighting (fast under software WebGL)")
    a.set_defaults(func=run)
