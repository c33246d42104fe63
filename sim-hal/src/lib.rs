//! # osif-sim: the simulated Franka Panda (being written)
