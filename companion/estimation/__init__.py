"""Estimators the adaptive controllers use: applied-wrench reconstruction, the ICL history
stack, the angular-velocity observer, projection of estimates onto physical bounds."""
