"""Fly a campaign on an existing Dask ``distributed`` cluster (optional extra ``blfquad[dask]``).

:class:`DaskExecutor` connects through :class:`distributed.Client` to a running scheduler
(``tcp://HOST:PORT``) and submits one task per chunk; the scheduler places them, re-runs a task
whose worker died on another worker (its ``allowed-failures`` setting), and this process writes
each finished chunk into the results folder as the local executor does.  Every worker process
builds the mission once (cached by the campaign's fingerprint) and flies its tasks' runs one at
a time; tasks on several threads of one worker run truly in parallel, since the compiled engine
releases the GIL.

Workers need the same blfquad (and numba, numpy) as this machine: :meth:`DaskExecutor.execute`
checks the version on every worker before submitting anything.

Starting a cluster by hand::

    dask scheduler --port 8786                                  # on the scheduler host
    dask worker tcp://HOST:8786 --nworkers 8 --nthreads 1       # on every worker host
    blfquad sweep pipe --runs 20000 --scheduler tcp://HOST:8786
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence

from .runner import CampaignError, Task, TaskEvent
from .spec import Campaign

_FLYERS: dict = {}
_LOCK = threading.Lock()


def _flyer(payload: dict, fingerprint: str):
    """The worker process's :class:`~blfquad.campaigns.flight.Flyer` for this campaign."""
    with _LOCK:
        flyer = _FLYERS.get(fingerprint)
        if flyer is None:
            from .flight import Flyer

            flyer = Flyer(Campaign.from_payload(payload))
            _FLYERS.clear()  # one campaign at a time per worker: keep memory bounded
            _FLYERS[fingerprint] = flyer
        return flyer


def fly_chunk_task(payload: dict, fingerprint: str, controller: str, runs: list):
    """The Dask task: fly ``runs`` of ``controller``; returns the chunk's Arrow table."""
    return _flyer(payload, fingerprint).fly_chunk(controller, runs)


def _worker_versions() -> dict:
    import numba
    import numpy

    import blfquad

    return dict(blfquad=blfquad.__version__, numpy=numpy.__version__, numba=numba.__version__)


def _import_distributed():
    try:
        import distributed
    except ImportError:
        from ..config import MissingExtra

        raise MissingExtra("--scheduler needs the 'distributed' package: "
                            "pip install 'blfquad[dask]'") from None
    return distributed


class DaskExecutor:
    """Fly tasks on a Dask ``distributed`` cluster.

    Parameters
    ----------
    address : str, optional
        Scheduler address, e.g. ``"tcp://10.0.0.5:8786"``.
    client : distributed.Client, optional
        An existing client instead of an address (not closed by this executor).
    retries : int
        Extra attempts of a task that raised (a dead worker's task is re-run by the scheduler).
    timeout : float
        Seconds to wait for the scheduler.
    """

    def __init__(self, address: str | None = None, *, client=None, retries: int = 2,
                 timeout: float = 30.0):
        if (address is None) == (client is None):
            raise ValueError("give exactly one of address or client")
        self.address = address
        self.client = client
        self.retries = int(retries)
        self.timeout = float(timeout)
        self.description = f"Dask cluster at {address or client.scheduler.address}"

    def _connect(self):
        distributed = _import_distributed()
        if self.client is not None:
            return self.client, False
        try:
            return distributed.Client(self.address, timeout=self.timeout), True
        except (OSError, TimeoutError) as err:
            raise CampaignError(f"--scheduler {self.address}: cannot connect ({err})") from None

    def _check_workers(self, client) -> None:
        import numba
        import numpy

        import blfquad

        here = dict(blfquad=blfquad.__version__, numpy=numpy.__version__,
                    numba=numba.__version__)
        try:
            versions = client.run(_worker_versions)
        except Exception as err:  # noqa: BLE001 - e.g. blfquad missing on a worker
            raise CampaignError(f"the cluster's workers cannot run blfquad ({type(err).__name__}: "
                                f"{err}); install the same blfquad on every worker") from None
        if not versions:
            raise CampaignError(f"the cluster at {client.scheduler.address} has no workers")
        for worker, v in versions.items():
            if v["blfquad"] != here["blfquad"]:
                raise CampaignError(f"worker {worker} has blfquad {v['blfquad']}, this machine "
                                    f"{here['blfquad']}: results would not be comparable")

    def execute(self, campaign: Campaign, tasks: Sequence[Task]) -> Iterator[TaskEvent]:
        """Submit ``tasks``; yield :class:`~blfquad.campaigns.runner.TaskEvent` s as they finish."""
        distributed = _import_distributed()
        client, owned = self._connect()
        futures = {}
        try:
            self._check_workers(client)
            payload = campaign.to_payload()
            fp = campaign.fingerprint
            [payload_future] = client.scatter([payload], broadcast=True, hash=False)
            for t in tasks:
                fut = client.submit(fly_chunk_task, payload_future, fp, t.controller,
                                    list(t.runs), key=f"blfquad-{fp[:10]}-{t.key}",
                                    pure=False, retries=self.retries)
                futures[fut] = t
            for fut in distributed.as_completed(list(futures)):
                t = futures.pop(fut)
                try:
                    table = fut.result()
                except distributed.KilledWorker as err:
                    yield TaskEvent("failed", t, reason=f"its workers kept dying ({err})")
                except Exception as err:  # noqa: BLE001 - reported with the runs it concerns
                    yield TaskEvent("failed", t, reason=f"{type(err).__name__}: {err}")
                else:
                    yield TaskEvent("done", t, table=table)
        finally:
            if futures:
                client.cancel(list(futures), force=True)
            if owned:
                client.close()
