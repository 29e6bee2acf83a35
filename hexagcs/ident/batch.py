"""Several axes identified (and their figures drawn) side by side in worker processes.

Each axis is independent work: the models, the residual tests and six figures. A campaign
of three axes on a two-core machine takes about half the time in two workers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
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


def _one(job: AxisJob, kw: dict[str, Any], figures_dir: Path | None):
    result = identify(job.est, validation=job.val, truth=job.truth, **kw)
    figures = None
    if figures_dir is not None:
        from hexagcs.ident.report import axis_figures  # matplotlib only when asked

        figures = axis_figures(result, figures_dir, job.truth)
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
    if workers <= 1 or len(jobs) <= 1:
        return [_one(job, identify_kw, out) for job in jobs]
    from hexagcs.workers import cpu_pool

    with cpu_pool(len(jobs), workers) as pool:
        futures = [pool.submit(_one, job, identify_kw, out) for job in jobs]
        return [f.result() for f in futures]
