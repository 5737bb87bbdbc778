"""The eligibility-trace sums of Watkins's Q(lambda) and Sarsa(lambda): one recursion for every engine.

With an episode's updates applied at its end, each step's error is known
before any update, and the total change of the entry visited at step ``k`` is

    S_k = sum_{t = k .. c_k} lambda^(t - k) * alpha * delta_t,

with ``c_k`` the first step ``t >= k`` after which the trace is cut (Watkins:
the next action is not greedy), or the last step. Horner's rule turns that
into one multiply-add per step, from the last step back:

    S_{T-1} = alpha * delta_{T-1},   S_k = alpha * delta_k + decay_k * S_{k+1},

where ``decay_k`` is ``lambda``, or 0.0 at a cut: O(T) per episode instead
of the T(T + 1) / 2 trace additions of the step-by-step backward view.

:func:`trace_sums` is written once and indexes time on the first axis only,
so the numpy reference (``learners.lambda_update``) runs it vectorised over
agents, on ``(T, n)`` views, and numba compiles it as it stands for the
kernels, on one agent's ``(T,)`` scratch: the same float operations in the
same order, hence bit-identical Q-tables (like :mod:`quicr_traffic.rewards`
and :mod:`quicr_traffic.streams`).
"""

from __future__ import annotations


def trace_sums(step, decay):
    """Turn each step's scaled error into the total change of that step's entry, in place.

    For ``k = T - 2`` down to ``0``: ``step[k] = step[k] + decay[k] * step[k + 1]``.
    A cut (``decay[k] = 0.0``) adds a zero, which leaves ``step[k]`` exact, so the
    cut is the same as stopping the sum there.

    Args:
        step: float64, shape ``(T, ...)``, time on axis 0: ``alpha * delta_t``
            in, ``S_t`` out. The numpy reference passes ``(T, n)``, the kernels ``(T,)``.
        decay: float64, the shape of ``step``: ``lambda`` where the trace of step
            ``k`` goes on to step ``k + 1``, 0.0 where it is cut; ``decay[T - 1]`` is not read.
    """
    for k in range(step.shape[0] - 2, -1, -1):
        step[k] = step[k] + decay[k] * step[k + 1]
