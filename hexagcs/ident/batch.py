"""Several axes identified (and their figures drawn) side by side in worker processes.

The work is shared out finer than by axis: three axes on two cores would leave one core
idle for a third of the time. Each axis runs ``identify`` in a thread of this process,
which fits the process-model candidates (most of the work) in the pool through
``identify(mapper=pool.map)``, and then draws its figures in the pool as well, one task
per figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hexagcs.ident.pipeline import IdentResult, identify
from hexagcs.ident.preprocess import IdData


@dataclass
class AxisJob:
    """One axis to identify: estimation data, optional validation data and truth."""

    est: IdData
    val: IdData | None = None
    truth: object | None = None
    #: Keywords of ``identify`` for this job only (e.g. its own ``cutoff_hz``), over the batch's.
    options: dict = field(default_factory=dict)


def _figure(kind: str, result: IdentResult, figures_dir: Path, truth: object | None) -> str:
    from hexagcs.ident.report import draw_figure  # matplotlib only when asked

    return draw_figure(kind, result, figures_dir, truth)


def _one(job: AxisJob, kw: dict[str, Any], figures_dir: Path | None, pool=None):
    mapper = map if pool is None else pool.map
    kw = {**kw, **job.options}
    result = identify(job.est, validation=job.val, truth=job.truth, mapper=mapper, **kw)
    figures = None
    if figures_dir is not None:
        from hexagcs.ident.report import FIGURE_KINDS

        # one task per figure: six small jobs pack onto the cores where one per axis left
        # a core idle while the last axis drew alone
        n = len(FIGURE_KINDS)
        names = mapper(_figure, FIGURE_KINDS, [result] * n, [figures_dir] * n, [job.truth] * n)
        figures = dict(zip(FIGURE_KINDS, names, strict=True))
    return result, figures


def identify_axes(
    jobs: Sequence[AxisJob],
    *,
    figures_dir: str | Path | None = None,
    workers: int = 1,
    **identify_kw: Any,
) -> list[tuple[IdentResult, dict[str, str] | None]]:
    """Identify every job with ``identify(**identify_kw)``, in order.

    Parameters
    ----------
    figures_dir
        When given, also draw each axis's report figures there (``report.axis_figures``);
        ``report.write_report`` takes them as ``figures``.
    workers
        Processes to use (1: in this process). Errors of any axis are raised here.

    Returns
    -------
    list of (IdentResult, figures or None)
    """
    out = Path(figures_dir) if figures_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    if workers <= 1 or not jobs:
        return [_one(job, identify_kw, out) for job in jobs]
    from concurrent.futures import ThreadPoolExecutor

    from hexagcs.ident.structures import DEFAULT_PROCESS_TYPES
    from hexagcs.workers import cpu_pool

    with cpu_pool(len(jobs) * len(DEFAULT_PROCESS_TYPES), workers) as pool:
        with ThreadPoolExecutor(len(jobs)) as threads:
            futures = [threads.submit(_one, job, identify_kw, out, pool) for job in jobs]
            return [f.result() for f in futures]
