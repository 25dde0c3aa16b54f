"""Spur-gear pair with a tooth-root crack: mesh stiffness, dynamics and a ROS 2 simulator node.

After Ren, Wang, Shi, Wu, "Investigation on Dynamic Characteristics of Spur Gear Transmission
System with Crack Fault", Machines 2022, 10, 664. The physics modules (``params``, ``geometry``,
``crack``, ``stiffness``, ``dynamics``, ``engine``) import neither ROS nor MCAP.
"""

__version__ = "0.1.0"
