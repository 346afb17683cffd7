"""Campaigns: many harness runs of one scenario with varied values (Monte-Carlo and sweeps)."""
