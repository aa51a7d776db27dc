//! The paper's ride–durability neural network (2-2-1 tansig, Levenberg–Marquardt).
