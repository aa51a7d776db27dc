//! Strain-life fatigue: Neuber + Ramberg–Osgood local stress-strain, SWT and friends.
