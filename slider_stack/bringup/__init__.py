"""Robot bring-up: scan, calibrate, check, stand (``slider bringup``) and the computer check (``slider doctor``)."""
