"""icl-gym: constrained MuJoCo tasks, constraint inference as inverse RL, and a safety-filter runtime.

``import icl_gym`` registers every task of ``registry/`` with Gymnasium (pure Python: the simulator is
imported only when an env is made)::

    >>> import gymnasium as gym
    >>> import icl_gym
    >>> env = gym.make("ICL/PointNavConstrained-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> info["cost"] in (0.0, 1.0)
    True
"""

from icl_gym.tasks.registry import register_all as _register_all

__version__ = "0.1.0"

_register_all()
