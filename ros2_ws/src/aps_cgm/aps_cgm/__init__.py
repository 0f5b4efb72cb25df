"""CGM: samples the plant every step, transmits only at self-triggered instants."""
