//! telestab-can
