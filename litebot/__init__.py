"""litebot: lightweight one-shot imitation learning on a CPU.

A tutorial package after the MEng thesis *Lightweight One-shot Imitation Learning* (LiteBot).
Importing ``litebot`` is cheap: it loads neither pybullet, ipywidgets nor torch; import
``litebot.sim`` or ``litebot.widgets`` when you want them.
"""

__version__ = "0.1.0"
