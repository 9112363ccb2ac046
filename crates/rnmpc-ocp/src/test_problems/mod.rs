//! Test problems with published solutions (filled by the HS collection work).
