"""Drive controllers: cascaded PI, PID speed loop, vector control."""
