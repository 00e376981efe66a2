"""Motion tools over a planned trajectory: retiming, simulation, rendering, animation, figures.

Imported by module (``viapoint.env.motion.retime``, ...): each pulls in its own heavy
dependency (toppra, matplotlib, imageio) only when used.
"""

__all__: list[str] = []
