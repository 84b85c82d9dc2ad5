"""Robot and camera backends: the MuJoCo world, real arms over their vendor protocols."""
