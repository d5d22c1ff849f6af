//! GPS time: a continuous count of seconds since the GPS epoch (1980-01-06 00:00:00 GPST), from
//! which the week and the time of week the runtime's GNSS code takes are derived. Records are
//! ordered by it, so week rollovers inside a log need no special case.

/// Seconds in a GPS week.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;

/// Days from 1970-01-01 to a civil date (proleptic Gregorian; H. Hinnant's `days_from_civil`).
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (month + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Days from 1970-01-01 to the GPS epoch, 1980-01-06.
const GPS_EPOCH_DAYS: i64 = 3_657;

/// A GPS time: seconds since the GPS epoch.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd)]
pub struct GpsTime(pub f64);

impl GpsTime {
    /// The GPS time of a calendar date and time given in GPS time (no leap seconds applied).
    pub fn from_calendar(
        year: i64,
        month: i64,
        day: i64,
        hour: i64,
        minute: i64,
        second: f64,
    ) -> Self {
        let days = days_from_civil(year, month, day) - GPS_EPOCH_DAYS;
        Self((days * 86_400 + hour * 3_600 + minute * 60) as f64 + second)
    }

    /// From a full GPS week number and a time of week, s.
    pub fn from_week_tow(week: u32, tow_s: f64) -> Self {
        Self(f64::from(week) * SECONDS_PER_WEEK + tow_s)
    }

    /// Full GPS week number.
    pub fn week(self) -> u32 {
        (self.0 / SECONDS_PER_WEEK).floor() as u32
    }

    /// Time of week, s, in `[0, 604800)`.
    pub fn time_of_week(self) -> f64 {
        self.0 - f64::from(self.week()) * SECONDS_PER_WEEK
    }
}

/// A two-digit RINEX 2 year: 80-99 are 1980-1999, 00-79 are 2000-2079 (RINEX 2.11, sec. 6.6).
pub fn four_digit_year(yy: i64) -> i64 {
    match yy {
        0..=79 => 2000 + yy,
        80..=99 => 1900 + yy,
        _ => yy,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oracles: the GPS epoch is week 0 tow 0; 2005-04-02 00:00 GPST is week 1316, tow 518 400
    /// (RTKLIB's spp_brdc_saas_0759.pos header: "week1316 518400.0s"); 2019-04-07 (the second
    /// week rollover) is week 2048 tow 0.
    #[test]
    fn calendar_to_week_and_time_of_week() {
        let epoch = GpsTime::from_calendar(1980, 1, 6, 0, 0, 0.0);
        assert_eq!(epoch.0, 0.0);
        let geonet = GpsTime::from_calendar(2005, 4, 2, 0, 0, 0.0);
        assert_eq!((geonet.week(), geonet.time_of_week()), (1316, 518_400.0));
        let end = GpsTime::from_calendar(2005, 4, 2, 0, 59, 30.0);
        assert_eq!(end.time_of_week(), 521_970.0);
        let rollover = GpsTime::from_calendar(2019, 4, 7, 0, 0, 0.0);
        assert_eq!((rollover.week(), rollover.time_of_week()), (2048, 0.0));
        assert_eq!(GpsTime::from_week_tow(1316, 518_400.0), geonet);
        assert_eq!(four_digit_year(5), 2005);
        assert_eq!(four_digit_year(99), 1999);
        assert_eq!(four_digit_year(2021), 2021);
    }
}
