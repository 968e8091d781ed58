"""Robot drivers behind `runtime.robot_io.Driver`: C MuJoCo sim and the Unitree UDP stubs."""
