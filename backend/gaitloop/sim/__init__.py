"""The simulator: virtual subjects, the virtual Lokomat and therapist, simulated studies and trials."""
