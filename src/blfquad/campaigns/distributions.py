"""The sampling distributions of a campaign's ``[vary]`` table.

This module holds the distributions a campaign draws its varied parameters from (the file
schema is :mod:`blfquad.campaigns.spec`, the parameters themselves
:mod:`blfquad.campaigns.parameters`): :class:`Fixed`, :class:`Uniform`, :class:`LogUniform`,
:class:`Normal` (optionally truncated to ``[low, high]``, by rejection) and :class:`Choice`,
discriminated by their ``dist`` field (:data:`Distribution`), and
:func:`parse_distribution_text`, the short form of ``--vary NAME=TEXT``.

Each distribution validates itself (``low > high``, a negative ``std``, a truncation window
with less than :data:`MIN_TRUNCATED_MASS` of probability are refused), states its
``support()`` (for the domain checks of :meth:`blfquad.campaigns.spec.Campaign.check`) and
draws one float with ``sample(rng)`` from the generator it is given
(:func:`blfquad.campaigns.spec.parameter_rng`).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import ConfigDict, Field, model_validator

from ..config import StrictModel


class Fixed(StrictModel):
    """Always ``value``."""

    dist: Literal["fixed"]
    value: float

    def support(self) -> tuple[float, float]:
        return self.value, self.value

    def sample(self, rng: np.random.Generator) -> float:
        return float(self.value)


class Uniform(StrictModel):
    """Uniform on ``[low, high]``."""

    dist: Literal["uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _order(self):
        if not self.low <= self.high:
            raise ValueError(f"uniform needs low <= high, got low = {self.low}, high = {self.high}")
        return self

    def support(self):
        return self.low, self.high

    def sample(self, rng):
        return float(rng.uniform(self.low, self.high))


class LogUniform(StrictModel):
    """Log-uniform on ``[low, high]``, ``0 < low <= high`` (for scales spanning decades)."""

    dist: Literal["loguniform"]
    low: float = Field(gt=0)
    high: float = Field(gt=0)

    @model_validator(mode="after")
    def _order(self):
        if not self.low <= self.high:
            raise ValueError(f"loguniform needs low <= high, got low = {self.low}, "
                             f"high = {self.high}")
        return self

    def support(self):
        return self.low, self.high

    def sample(self, rng):
        return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))


#: batches of 64 draws a truncated normal tries before giving up (never reached in practice)
MAX_BATCHES = 1000

#: smallest probability of a truncated normal's window: below it the distribution is refused
#: as (practically) impossible rather than sampled by endless rejection.
MIN_TRUNCATED_MASS = 1e-3


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


class Normal(StrictModel):
    """Normal ``(mean, std)``, truncated to ``[low, high]`` (default unbounded) by rejection."""

    # low/high may be infinite (the untruncated default); mean and std must be finite
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=True)

    dist: Literal["normal"]
    mean: float
    std: float = Field(ge=0)
    low: float = -math.inf
    high: float = math.inf

    @model_validator(mode="after")
    def _window(self):
        for key in ("mean", "std"):
            if not math.isfinite(getattr(self, key)):
                raise ValueError(f"normal needs a finite {key}, got {getattr(self, key)}")
        for key in ("low", "high"):
            if math.isnan(getattr(self, key)):
                raise ValueError(f"normal needs a number (or +-inf) as {key}, got nan")
        if not self.low <= self.high:
            raise ValueError(f"normal needs low <= high, got low = {self.low}, high = {self.high}")
        if self.std == 0:
            if not self.low <= self.mean <= self.high:
                raise ValueError(f"normal with std = 0 has all its mass at mean = {self.mean}, "
                                 f"outside [low, high] = [{self.low}, {self.high}]")
            return self
        mass = self.window_mass()
        if mass < MIN_TRUNCATED_MASS:
            raise ValueError(f"normal(mean = {self.mean}, std = {self.std}) has probability "
                             f"{mass:.2g} in [low, high] = [{self.low}, {self.high}] "
                             f"(< {MIN_TRUNCATED_MASS:g}): move the window or the mean")
        return self

    def window_mass(self) -> float:
        """Probability of ``[low, high]`` under the untruncated normal."""
        if self.std == 0:
            return 1.0 if self.low <= self.mean <= self.high else 0.0
        return _phi((self.high - self.mean) / self.std) - _phi((self.low - self.mean) / self.std)

    def support(self):
        if self.std == 0:
            return self.mean, self.mean
        return self.low, self.high

    def sample(self, rng):
        if self.std == 0:
            return float(self.mean)
        # acceptance >= MIN_TRUNCATED_MASS: a batch of 64 fails with probability <= 0.94, so
        # MAX_BATCHES in a row fail with probability < 1e-25; bounded all the same
        for _ in range(MAX_BATCHES):
            draws = rng.normal(self.mean, self.std, 64)
            ok = draws[(draws >= self.low) & (draws <= self.high)]
            if ok.size:
                return float(ok[0])
        raise ValueError(f"normal(mean = {self.mean}, std = {self.std}) truncated to "
                         f"[{self.low}, {self.high}]: no draw inside after "
                         f"{MAX_BATCHES * 64} tries")


class Choice(StrictModel):
    """One of ``values`` (with optional ``weights``, normalised)."""

    dist: Literal["choice"]
    values: list[float] = Field(min_length=1, max_length=100_000)
    weights: list[float] | None = None

    @model_validator(mode="after")
    def _weights(self):
        if self.weights is not None:
            if len(self.weights) != len(self.values):
                raise ValueError(f"choice has {len(self.values)} values but "
                                 f"{len(self.weights)} weights")
            if any(not math.isfinite(w) or w < 0 for w in self.weights) or sum(self.weights) <= 0:
                raise ValueError(f"choice weights must be >= 0 with a positive sum, got "
                                 f"{self.weights}")
        return self

    def support(self):
        return min(self.values), max(self.values)

    def sample(self, rng):
        p = None
        if self.weights is not None:
            p = np.asarray(self.weights, float) / sum(self.weights)
        return float(self.values[int(rng.choice(len(self.values), p=p))])


Distribution = Annotated[Fixed | Uniform | LogUniform | Normal | Choice,
                         Field(discriminator="dist")]


def parse_distribution_text(text: str) -> dict:
    """The short form of ``--vary NAME=TEXT`` as a distribution table.

    ``0.5`` (fixed), ``uniform:LOW,HIGH``, ``loguniform:LOW,HIGH``,
    ``normal:MEAN,STD[,LOW,HIGH]``, ``choice:A,B,...`` or ``fixed:VALUE``.

    Raises
    ------
    ValueError
        Naming what was expected.
    """
    text = text.strip()
    kind, sep, rest = text.partition(":")
    if not sep:
        try:
            return {"dist": "fixed", "value": float(text)}
        except ValueError:
            raise ValueError(f"expected a number or KIND:ARGS (uniform:0.3,1.0, "
                             f"normal:0,0.05[,low,high], loguniform:a,b, choice:a,b,..., "
                             f"fixed:v), got {text!r}") from None
    try:
        args = [float(a) for a in rest.split(",") if a.strip()]
    except ValueError:
        raise ValueError(f"{kind}: arguments must be numbers, got {rest!r}") from None
    kind = kind.strip().lower()
    shapes = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "fixed": ("value",)}
    if kind in shapes:
        if len(args) != len(shapes[kind]):
            raise ValueError(f"{kind} takes {', '.join(shapes[kind])}, got {rest!r}")
        return {"dist": kind, **dict(zip(shapes[kind], args))}
    if kind == "normal":
        if len(args) not in (2, 4):
            raise ValueError(f"normal takes mean,std or mean,std,low,high, got {rest!r}")
        return {"dist": "normal", **dict(zip(("mean", "std", "low", "high"), args))}
    if kind == "choice":
        return {"dist": "choice", "values": args}
    raise ValueError(f"unknown distribution {kind!r} (known: fixed, uniform, loguniform, normal, "
                     f"choice)")
