// The CSV input of drumsim's analysis commands (`fit`, `model fit`, `plot kt|hinge|
// critical`): a comma-separated file with a header row, read whole into strings,
// and the typed readers over it. Every error is INVALID_ARGUMENT naming the file,
// its line, the column and the value (and the allowed range where there is one);
// a file that cannot be opened is a FileError (client/cli_errors.h: exit 1).
#ifndef DRUM_CLIENT_CSV_TABLE_H_
#define DRUM_CLIENT_CSV_TABLE_H_

#include <cstddef>
#include <string>
#include <vector>

#include "base/status.h"

namespace drum::client {

struct CsvTable {
  std::string path;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;  // every row has header.size() cells, trimmed
  std::vector<int> line_numbers;               // 1-based file line of each row
};

// `s` without leading and trailing white space.
std::string Trim(const std::string& s);

// Reads `path`; blank lines and lines starting with '#' are skipped, the first
// other line is the header. `flag` names the option in the "cannot open" error.
StatusOr<CsvTable> ReadCsv(const std::string& path, const std::string& flag);

// The index of column `name`, or -1.
int ColumnIndex(const CsvTable& t, const std::string& name);
// The index of column `name`; INVALID_ARGUMENT listing the header if it is missing.
StatusOr<int> RequireColumn(const CsvTable& t, const std::string& name);
// Cell (row, col) as a finite number.
StatusOr<double> CellNumber(const CsvTable& t, size_t row, int col);
// "PATH line N: column 'C' value V is out of range (allowed: ALLOWED)".
Status RowError(const CsvTable& t, size_t row, const std::string& column, double value,
                const std::string& allowed);
// The named numeric columns of every row, row-major.
StatusOr<std::vector<std::vector<double>>> ReadColumns(const CsvTable& t,
                                                       const std::vector<std::string>& names);

// The optional `regime` column (discrete, continuous, or empty) of `rows`: the
// runs' own regimes, which veto a contradicting "no transition" answer as the
// service's fits do (analysis::HingeOptionsFromRegimes). Empty when absent.
StatusOr<std::vector<std::string>> ReadRegimes(const CsvTable& t, const std::vector<size_t>& rows);

}  // namespace drum::client

#endif  // DRUM_CLIENT_CSV_TABLE_H_
