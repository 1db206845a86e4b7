//! lwrd: hard-real-time torque control for the KUKA LWR IV+ over FRI.
