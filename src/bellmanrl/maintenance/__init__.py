"""Predictive maintenance of machines whose components fail at Weibull-distributed times."""
