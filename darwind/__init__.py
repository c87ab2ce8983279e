"""darwind: the daemon that makes a ROBOTIS DARwIn-OP walk."""

__version__ = "0.1.0"
