"""Robot logs: read (CSV, Parquet, MCAP, ROS 2 bag), validate, resample into transitions; write."""
