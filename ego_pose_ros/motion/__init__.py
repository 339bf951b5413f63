"""Motion from mocap: BVH reading, validation, retargeting and resampling; the Motion type."""
