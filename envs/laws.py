"""Which force law an environment runs: a name, a file, or an object.

The environments accept, as `law`:

* a shipped law's name (``"robot"``, ``"baseline"``) or a path to a force-law
  JSON file, loaded once per process through `crawler.robot.law.LatticeLaw.load`
  (a missing shipped law raises FileNotFoundError naming the command that
  builds it);
* a `crawler.robot.law.LatticeLaw`;
* any object with a ``lattice_law()`` method returning one, e.g. the TEST
  fixture `crawler.robot.testing.AnalyticTestLaw()`; being a small frozen dataclass
  it pickles, so it also works in `gymnasium.vector.AsyncVectorEnv` workers.

Loaded laws are cached so that every env of one law shares one numba kernel,
hence one compiled passive callback (crawler.robot.callback) for all of them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crawler.robot.law import LatticeLaw

_LOADED: dict[str, LatticeLaw] = {}


def resolve_law(law: Any) -> LatticeLaw:
    """The LatticeLaw that `law` names or is (see the module docstring).

    Raises:
        FileNotFoundError: a named or file law does not exist (the message names
            the command that builds a shipped law).
        TypeError: `law` is none of the accepted kinds.
    """
    if isinstance(law, LatticeLaw):
        return law
    if isinstance(law, str | Path):
        key = str(law)
        if key not in _LOADED:
            _LOADED[key] = LatticeLaw.load(law)
        return _LOADED[key]
    make = getattr(law, "lattice_law", None)
    if callable(make):
        resolved = make()
        if not isinstance(resolved, LatticeLaw):
            raise TypeError(f"{type(law).__name__}.lattice_law() returned {type(resolved).__name__}, not a LatticeLaw")
        return resolved
    raise TypeError(
        f"law must be a shipped law name, a force-law file path, a LatticeLaw or an object with "
        f"lattice_law(); got {type(law).__name__}"
    )
