"""Motion: collision model, planning, Cartesian lines and Ruckig timing for the arm."""
