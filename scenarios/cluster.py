"""The Dask clients of `scenarios.execution`: a fresh local cluster (`--workers N`) or a running
scheduler (`--cluster ADDRESS`).

A scheduler is first asked who it is over a connection of its own, closed at once, within
`CONNECT_TIMEOUT` seconds: an address that is malformed, of a scheme without a network
(`inproc://`), closed, silent, or answered by anything but a Dask scheduler (any TCP service: its
bytes would be read as Dask's frame lengths) is one line and exit status 2, without waiting for
the half-made client that `distributed.Client` would leave behind to time out at exit.
"""
import asyncio
import contextlib
import logging

from warpfrs.errors import InputError

CONNECT_TIMEOUT = 10  # s to reach a --cluster scheduler and hear its identity
NETWORK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


@contextlib.contextmanager
def connect(workers: int = None, cluster: str = None, retries: int = 2):
    """A Dask client of a fresh local cluster of `workers` processes, or of the scheduler at
    `cluster`; `retries` worker deaths a unit may survive on the local cluster."""
    flag = "--cluster" if cluster is not None else "--workers"
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError(f"{flag}: needs Dask distributed (pip install dask distributed)") from None
    if cluster is not None:
        check_scheduler(cluster)
        try:
            client = Client(cluster, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except Exception as exc:  # it answered the probe: anything now is one line too
            raise InputError(f"--cluster {cluster}: no Dask scheduler answers there ({_reason(exc)})") from None
        with client:
            yield client
        return
    settings = {"distributed.scheduler.allowed-failures": retries, "distributed.scheduler.worker-saturation": 1.0}
    with dask.config.set(settings):
        local = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                             silence_logs=logging.ERROR)
    with local, Client(local, set_as_default=False) as client:
        yield client


def check_scheduler(address: str) -> None:
    """InputError in one line, within `CONNECT_TIMEOUT` s, unless a Dask scheduler answers at `address`."""
    from distributed.comm import connect as open_comm
    from distributed.comm import parse_address

    fail = f"--cluster {address}: no Dask scheduler answers there"
    try:
        scheme, _ = parse_address(address)
    except (ValueError, TypeError) as exc:
        raise InputError(f"{fail} ({_reason(exc)})") from None
    if scheme not in NETWORK_SCHEMES:
        raise InputError(f"{fail} ({scheme}:// is not a network address; expected tcp://HOST:PORT)")

    async def identity():
        comm = await open_comm(address, timeout=CONNECT_TIMEOUT)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), CONNECT_TIMEOUT))
    except (asyncio.TimeoutError, TimeoutError):
        raise InputError(f"{fail} (no answer within {CONNECT_TIMEOUT} s)") from None
    except MemoryError:
        raise InputError(f"{fail} (what answers does not speak Dask's protocol)") from None
    except Exception as exc:
        raise InputError(f"{fail} ({_reason(exc)})") from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise InputError(f"{fail} (what answers is not a Dask scheduler)")


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())[:200]
    return text or type(exc).__name__
