"""Progress bars of the long ``fjm`` commands: elapsed and remaining time, on a terminal only."""

from __future__ import annotations

from tqdm import tqdm


def bar(total: float, desc: str, enabled: bool = True, unit: str = "it") -> tqdm:
    """A bar of ``total`` steps on stderr; silent when ``enabled`` is false (``--json``) or stderr
    is not a terminal (CI, pipes, tests)."""
    return tqdm(total=total, desc=desc, unit=unit, disable=None if enabled else True, leave=False,
                dynamic_ncols=True)
