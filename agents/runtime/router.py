"""The embedded zenoh router: a Python session opened in router mode.

``python -m agents.runtime.router --listen tcp/127.0.0.1:7447`` routes until SIGINT/SIGTERM, then
closes its session and exits 0. It prints ``ready <endpoint>`` on stdout once it listens, so whoever
started it can synchronise on that line instead of sleeping.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys

import zenoh

from agents.runtime.lifetime import die_with_parent
from protocol.bus.transport import DEFAULT_ENDPOINT, TransportConfig, ZenohTransport

__all__ = ["main", "serve"]


async def serve(listen: list[str], connect: list[str], config_file: str | None) -> int:
    """Open the router session, announce readiness, route until signalled."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    config = TransportConfig(mode="router", listen=tuple(listen), connect=tuple(connect),
                             config_file=config_file)
    try:
        transport = await asyncio.to_thread(ZenohTransport, config)
    except Exception as exc:  # zenoh raises ZError; say which endpoint failed and why
        print(f"router: cannot listen on {', '.join(listen)}: {exc}", file=sys.stderr)
        return 1
    try:
        print(f"ready {' '.join(listen)}", flush=True)
        await stop.wait()
    finally:
        transport.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse arguments and run the router."""
    die_with_parent()
    # zenoh's own log on stderr: errors by default, more with RUST_LOG (e.g. zenoh=debug);
    # the supervisor writes it to the run's router.log.
    zenoh.init_log_from_env_or("error")
    p = argparse.ArgumentParser(prog="boxpush router", description="Run a zenoh router.")
    p.add_argument("--listen", action="append", default=None)
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--zenoh-config")
    args = p.parse_args(argv)
    return asyncio.run(serve(args.listen or [DEFAULT_ENDPOINT], args.connect, args.zenoh_config))


if __name__ == "__main__":
    sys.exit(main())
