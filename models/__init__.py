"""Model files (URDF, package.xml), shipped with the package and found through Drake's package map."""
