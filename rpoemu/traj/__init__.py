"""Trajectories: readers (CSV, CCSDS OEM/AEM), the Clohessy-Wiltshire generator, lab mapping,
the ruckig base/platform split and the preflight. Imports neither zenoh nor can."""
