"""The engine cylinders' geometry and port timing: each rule written once, for every user.

Cylinder 1 sits on the +x side (``side = +1``), cylinder 2 on the -x side (``side = -1``); x = 0
is mid-stroke, the nominal TDCs are at +-x_tdc and each head lies a clearance length c beyond
its TDC. The plant's compiled core, the lower bound of the optimal reference and the starters'
own models (which read the same rules off the data sheet) all call these functions, so that one
convention holds everywhere:

* closed: a cylinder holds a trapped charge while its piston is beyond its exhaust port towards
  its head, ``side * x > x_port``; exactly at the port it is open. (Blow-by past the rings then
  changes the charge: gas_spring.py.)
* volume: the gas column between the piston and the head is x_tdc + c - side * x long, and the
  volume is the piston area times that length (A c at the TDC, zero at the head).
* direction of motion: the sign of the velocity, +1 towards +x (cylinder 1's head); at rest
  (v = 0, either zero) whatever the caller holds: its previous direction, or 0. A piston moves
  towards its own head (compresses its cylinder) when ``side * v > 0``.

They are compiled functions (numba), callable from the compiled core and from plain Python
alike; on numpy arrays they work element by element, with numpy's broadcasting. The
expressions keep one order of operations, so every caller gets the same bits.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def cylinder_closed(x, side, x_port):
    """Whether cylinder ``side`` (+1: cylinder 1 on +x, -1: cylinder 2) holds a trapped charge
    at position x (m): its piston is beyond the port, ``side * x > x_port``; at the port itself
    it is open. x_port (m, signed as for cylinder 1) is the data sheet's exhaust port position
    above BDC less the TDC amplitude."""
    return side * x > x_port


@njit(cache=True, inline="always")
def gas_column(x, side, x_tdc, clearance):
    """Length of cylinder ``side``'s gas column at position x, m: from the piston to the head,
    which lies the clearance length beyond the TDC, ``x_tdc + clearance - side * x`` (the
    volume over the piston area; ``clearance`` at the TDC, zero at the head)."""
    return x_tdc + clearance - side * x


@njit(cache=True, inline="always")
def gas_volume(x, side, x_tdc, clearance, area):
    """Gas volume of cylinder ``side`` at position x, m^3: the piston area times the gas
    column, ``area * (x_tdc + clearance - side * x)``."""
    return area * gas_column(x, side, x_tdc, clearance)


@njit(cache=True, inline="always")
def motion_direction(v, at_rest):
    """The direction of motion at velocity v (m/s): 1.0 for v > 0 (towards +x), -1.0 for v < 0,
    ``at_rest`` (as a float) for v = 0 of either sign. A NaN velocity gives -1.0, as the
    ``1 if v > 0 else -1`` this replaces did."""
    if v > 0.0:
        return 1.0
    if v == 0.0:
        return float(at_rest)
    return -1.0


@njit(cache=True, inline="always")
def moving_towards_head(v, side):
    """Whether the piston of cylinder ``side`` moves towards that cylinder's head at velocity v
    (compressing it, or covering its port): ``side * v > 0``; not at rest."""
    return side * v > 0.0
