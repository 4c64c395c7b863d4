"""formation-tether: a leash that pulls an agent back once it strays too far from the leader."""

from .tether import Tether

__all__ = ["Tether"]
