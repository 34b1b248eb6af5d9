"""Built-in robot descriptions and scenes shipped with pin_nh (installed as ``pin_nh.robots``)."""
