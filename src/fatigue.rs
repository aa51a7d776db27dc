//! Coil-spring fatigue chain: spring force → nominal stress → rainflow → damage (Miner).
