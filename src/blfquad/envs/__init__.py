"""Gymnasium environments (optional extra ``gym``: ``pip install "blfquad[gym]"``).

:class:`MissionEnv` flies a blfquad mission one control period per step on the compiled engine;
:func:`make_vector_env` flies many vehicles as a :mod:`gymnasium.vector` environment.  The id
``"blfquad/Mission-v0"`` is registered with Gymnasium
(``gymnasium.make("blfquad/Mission-v0", mission="ring")``, ``gymnasium.make_vec(...)``).
"""

try:
    import gymnasium
except ImportError as err:  # pragma: no cover - the extra is missing
    raise ImportError('blfquad.envs needs Gymnasium: pip install "blfquad[gym]"') from err

from .mission import ACTIONS, MissionEnv, action_box, make_vector_env

ENV_ID = "blfquad/Mission-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point="blfquad.envs.mission:MissionEnv")

__all__ = ["ACTIONS", "ENV_ID", "MissionEnv", "action_box", "make_vector_env"]
