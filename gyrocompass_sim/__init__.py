"""gyrocompass_sim: a physics-based marine two-rotor gyrocompass simulator (Roitenberg 1964)."""

__version__ = "0.1.0"
