"""The digital twin: real-time MuJoCo SLIDER behind the robot's own protocols (slcan CAN ptys, the Pico line), and `slider walk`."""
