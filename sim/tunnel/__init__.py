"""Tunnel geometry: rock, floor, face, steel arches and clutter as one labelled mesh."""

from sim.tunnel.clutter import ClutterItem
from sim.tunnel.tunnel import Tunnel, build_tunnel

__all__ = ["ClutterItem", "Tunnel", "build_tunnel"]
