"""forkpilot: perception and guidance for industrial trucks (Mazo et al., fork-lift guided by vision,
ultrasonic and infrared sensors)."""

__version__ = "0.1.0"
