//! Test support shared by the unit tests: the chi-square harness.

pub mod chi2;

/// Number of chi-square tests in the whole suite, for the Šidák correction of each test's
/// significance level: keep it at least the number of `chi2_test_sphere` calls.
pub const CHI2_TEST_COUNT: usize = 24;
